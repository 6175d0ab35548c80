"""The QA report of a project: every visual segment checked, the forecast checked against the
drives, a verdict; as one :class:`QaReport` the CLI, the app and the exporters share."""

from __future__ import annotations

import datetime as dt
import json
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geoloc_studio.errors import InputError
from geoloc_studio.qa.config import QaConfig
from geoloc_studio.qa.coverage import Coverage, Density, keyframe_coverage, point_density
from geoloc_studio.qa.forecast_check import DriveComparison, Stretch, compare_drive, mode_stretches
from geoloc_studio.qa.packs import PackCheck, check_pack
from geoloc_studio.qa.reloc import RelocEvidence, relocalisation_evidence
from geoloc_studio.qa.verdict import NEEDS_WORK, READY, project_verdict, segment_verdict

SCHEMA_VERSION = 1


@dataclass
class SegmentQa:
    id: str
    start_m: float
    end_m: float
    margin_m: float
    pack: PackCheck
    coverage: Coverage | None
    density: Density | None
    reloc: RelocEvidence
    verdict: str = NEEDS_WORK
    reasons: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def length_m(self) -> float:
        return self.end_m - self.start_m

    def to_dict(self) -> dict:
        c, d = self.coverage, self.density
        mapped = None
        if c is not None and np.isfinite(c.mapped_start_m):
            mapped = max(0.0, min(c.mapped_end_m, self.end_m) - max(c.mapped_start_m, self.start_m))
        return {
            "id": self.id, "verdict": self.verdict, "reasons": self.reasons, "notes": self.notes,
            "start_m": self.start_m, "end_m": self.end_m, "length_m": self.length_m, "margin_m": self.margin_m,
            "map_pack": self.pack.to_dict(),
            "mapped_length_m": self.pack.mapped_length_m, "mapped_in_segment_m": mapped,
            "coverage": None if c is None else {
                "radius_m": c.radius_m, "share": c.share, "covered_m": c.covered_m,
                "gaps": [g.to_dict() for g in c.gaps], "longest_gap_m": c.longest_gap_m,
                "keyframes_in_segment": c.keyframes_in_segment,
                "mapped_start_m": c.mapped_start_m, "mapped_end_m": c.mapped_end_m},
            "density": None if d is None else {
                "bin_m": d.bin_m, "total_points": d.total_points, "edges_m": d.edges_m.tolist(),
                "points_per_bin": d.points.tolist(), "in_segment": d.in_segment.tolist(),
                **{f"{k}_per_bin" if k != "sparsest_bin_m" else k: v for k, v in d.stats().items()}},
            "relocalisation": self.reloc.to_dict(),
        }


@dataclass
class QaReport:
    project: str
    root: Path
    created_utc: str
    config: QaConfig
    route_length_m: float
    segments_source: str  # "project" or "forecast proposals"
    segments: list[SegmentQa]
    gnss_segments: list[dict]
    forecast: dict  # available, message, epochs/window
    drives: list[DriveComparison]
    stretches: list[Stretch]  # the mode layer: segments and the GNSS stretches between them
    warnings: list[str] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)  # project-level: why it is not ready beyond its segments

    @property
    def verdict(self) -> str:
        return NEEDS_WORK if self.reasons else project_verdict([s.verdict for s in self.segments])

    @property
    def exit_code(self) -> int:
        return 0 if self.verdict == READY else 1

    def to_dict(self) -> dict:
        from geoloc_studio.mapping.relocalise import json_safe

        return json_safe({
            "schema_version": SCHEMA_VERSION, "project": self.project, "created_utc": self.created_utc,
            "verdict": self.verdict, "reasons": self.reasons, "route_length_m": self.route_length_m,
            "segments_source": self.segments_source,
            "segments": [s.to_dict() for s in self.segments], "gnss_segments": self.gnss_segments,
            "forecast_vs_drives": {**self.forecast, "rule": self.config.bad_rule(),
                                   "drives": [d.to_dict() for d in self.drives]},
            "warnings": self.warnings, "thresholds": self.config.to_dict(),
        })

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n"


def build_report(project, drive: str | None = None, config: QaConfig | None = None, progress=None) -> QaReport:
    """Check every visual segment of ``project`` (a :class:`~geoloc_studio.project.Project` or its
    folder) and compare the forecast with every drive. ``drive`` names the QA drive whose saved
    relocalisation is the evidence (default: the newest usable run per segment)."""
    from geoloc_studio.drives.coverage import project_segments
    from geoloc_studio.errors import GeolocError
    from geoloc_studio.forecast.pipeline import load_cached
    from geoloc_studio.project import Project
    from geoloc_studio.qa.drivefixes import load_drive_fixes
    from geoloc_studio.route import load_project_route

    if not isinstance(project, Project):
        project = Project.load(project)
    config = config or QaConfig()
    say = progress or (lambda f, m: None)
    model = project.model
    if drive is not None and drive not in [d.name for d in model.inputs.drives]:
        known = ", ".join(d.name for d in model.inputs.drives) or "none"
        raise InputError(f"{project.file}: no drive {drive!r} (drives: {known})", project.file)
    say(0.0, "route")
    route = load_project_route(project)
    route_xy = np.column_stack([route.x_m, route.y_m])
    route_ch = np.asarray(route.chainage_m, float)
    segments = project_segments(project)
    warnings: list[str] = []
    source = "project" if model.segments else "forecast proposals"
    if not model.segments and segments:
        warnings.append("the project has no saved segments: the forecast's proposals are checked")
    fixes_cache: dict[str, object] = {}
    drive_errors: dict[str, str] = {}

    def fixes_of(name: str):
        if name not in fixes_cache:
            fixes_cache[name] = None
            try:
                fixes_cache[name] = load_drive_fixes(project, model.drive(name), route_xy, config)
            except KeyError:
                drive_errors[name] = f"drive '{name}' is not in {project.file.name}"
            except GeolocError as exc:
                drive_errors[name] = str(exc).replace(f"{project.root}/", "")
            except Exception as exc:  # noqa: BLE001 - a recording the readers choke on is reported, not fatal
                drive_errors[name] = f"drive '{name}': cannot read it ({type(exc).__name__}: {exc})"
        return fixes_cache[name]

    visual = [s for s in segments if s.mode == "visual"]
    out: list[SegmentQa] = []
    for k, seg in enumerate(visual):
        say(0.05 + 0.6 * k / max(len(visual), 1), f"{seg.id}: map pack")
        pack = check_pack(project, seg, config)
        margin = float((pack.built_for or {}).get("margin_m", model.forecast.margin_m) or model.forecast.margin_m)
        cov = dens = None
        if pack.valid:
            try:
                kf = pack.pack.keyframes()
                cov = keyframe_coverage(kf["centres_m"][:, :2], route_xy, route_ch, seg.start_m, seg.end_m,
                                        config.coverage_radius_m)
                say(0.05 + 0.6 * (k + 0.5) / max(len(visual), 1), f"{seg.id}: point density")
                pts = pack.pack.load().points_m[:, :2]
                dens = point_density(pts, route_xy, route_ch, seg.start_m, seg.end_m,
                                     (seg.start_m - margin, seg.end_m + margin), config.density_bin_m)
            except (GeolocError, KeyError, ValueError, IndexError) as exc:
                # checksums match but the content does not parse: a pack written by something else
                pack.valid, cov, dens = False, None, None
                pack.error = f"{pack.path}: contents unreadable ({type(exc).__name__}: {exc})".replace(
                    f"{project.root}/", "")
        reloc = relocalisation_evidence(project, seg, pack.source_drive, drive, route_xy, route_ch, fixes_of, config)
        sq = SegmentQa(seg.id, float(seg.start_m), float(seg.end_m), margin, pack, cov, dens, reloc)
        sq.verdict, sq.reasons, sq.notes = segment_verdict(sq, config, str(project.root))
        out.append(sq)

    gnss_segments = [{"id": s.id, "start_m": float(s.start_m), "end_m": float(s.end_m)} for s in segments
                     if s.mode != "visual"]
    stretches = mode_stretches(segments, float(route.length_m))
    say(0.7, "forecast")
    forecast = load_cached(project)
    drives: list[DriveComparison] = []
    if forecast is None:
        fc = {"available": False, "message": f"no current forecast (never run, or its inputs changed since): run "
                                             f"`geoloc-studio forecast {project.root}` first; the drives are not compared"}
    else:
        t = forecast.times_utc
        fc = {"available": True, "message": "", "window_utc": [str(t[0]) + "Z", str(t[-1]) + "Z"],
              "step_s": forecast.settings.get("step_s"), "samples": forecast.n_samples,
              "sample_spacing_m": forecast.settings.get("sample_spacing_m"),
              "fix_rule": f">= {forecast.settings.get('min_satellites')} usable satellites and PDOP <= "
                          f"{forecast.settings.get('max_pdop')} at the sample and epoch; a sample with a fix whose rays "
                          f"leave a partial DSM where something could hide is 'forecast unknown': its own row of the "
                          f"table, left out of the agreement (no fix at the epoch stays 'denied': hidden "
                          f"obstructions could only make it worse)"}
        for i, d in enumerate(model.inputs.drives):
            say(0.7 + 0.3 * i / max(len(model.inputs.drives), 1), f"drive {d.name}")
            fixes = fixes_of(d.name)
            if fixes is None:
                drives.append(DriveComparison(d.name, "unreadable", drive_errors.get(d.name, "")))
                continue
            drives.append(compare_drive(forecast, fixes, stretches, config))
        for c in drives:
            for m in c.missed:
                warnings.append(f"drive '{c.drive}': GNSS bad over {m['start_m']:.0f}-{m['end_m']:.0f} m "
                                f"({m['samples']} samples) where the forecast expected a fix and no visual segment "
                                f"lies")
    warnings.extend(drive_errors.values())
    reasons = []
    if not segments and forecast is None:
        # no segments may mean "GNSS everywhere" only when a current forecast says so
        reasons.append(f"no segments and no current forecast: nothing says where GNSS fails; run "
                       f"`geoloc-studio forecast {project.root}` first")
    say(1.0, "report ready")
    return QaReport(model.name, project.root, dt.datetime.now(dt.UTC).isoformat(timespec="seconds"), config,
                    float(route.length_m), source, out, gnss_segments, fc, drives, stretches, warnings, reasons)


def _checked_target(path: Path) -> Path:
    """The file to write for ``path``: a symlink's target; a path that exists and is not a regular
    file (folder, device, FIFO) is refused."""
    path = Path(os.path.realpath(path)) if path.is_symlink() else path
    try:
        st = path.stat()
    except FileNotFoundError:
        return path
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{path}: exists and is not a regular file; refusing to replace it", path)
    return path


def report_paths(report: QaReport, html_path: str | Path | None = None) -> dict[str, Path]:
    """Where :func:`write_report` writes: ``html`` (default PROJECT/qa/report.html) with its ``md``
    and ``json`` twins beside it (same name, other suffix)."""
    html = Path(html_path) if html_path is not None else report.root / "qa" / "report.html"
    if html.suffix.lower() not in (".html", ".htm"):
        raise InputError(f"{html}: the report is HTML; name it *.html (the .md and .json go beside it)", html)
    return {"html": html, "md": html.with_suffix(".md"), "json": html.with_suffix(".json")}


def write_report(report: QaReport, html_path: str | Path | None = None) -> dict[str, Path]:
    """Write the HTML, Markdown and JSON of ``report`` (each atomically); return their paths."""
    from geoloc_studio.fsutil import atomic_write_text
    from geoloc_studio.qa.html import render_html
    from geoloc_studio.qa.markdown import render_markdown

    paths = {k: _checked_target(p) for k, p in report_paths(report, html_path).items()}
    texts = {"json": report.to_json(), "md": render_markdown(report), "html": render_html(report)}
    for kind in ("json", "md", "html"):
        try:
            atomic_write_text(paths[kind], texts[kind])
        except OSError as exc:
            raise InputError(f"{paths[kind]}: cannot write the report ({exc.strerror or exc})", paths[kind]) from exc
    return paths
