"""What every exporter reads: the project's mode stretches (segments and the GNSS stretches
between them) with the forecast numbers, map-pack state and QA verdict of each, plus the route.

Everything is loaded on first use, so a format pays only for what it writes. A missing piece
raises :class:`MissingInput` whose message is the command to run first.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from geoloc_studio.errors import GeolocError, InputError
from geoloc_studio.fsutil import sha256_file

#: Where `geoloc-studio qa` leaves its JSON (the QA engineer's contract).
QA_REPORT = Path("qa") / "report.json"


class MissingInput(GeolocError):
    """An export needs something the project does not have yet; the message says what to run."""


@dataclass
class PackState:
    """A visual segment's map pack as found on disk."""

    path: str  # project-relative
    status: str  # "verified", "missing", "corrupt", "stale"
    detail: str = ""
    manifest: dict | None = None
    manifest_sha256: str = ""

    @property
    def usable(self) -> bool:
        return self.status == "verified"


@dataclass
class Stretch:
    """One piece of the route's mode layer: a project segment, or a GNSS stretch between them."""

    id: str
    kind: str  # "segment" or "gnss-stretch"
    mode: str  # "gnss" or "visual"
    source: str  # "auto" / "manual" (segments), "between segments" (stretches)
    start_m: float
    end_m: float
    availability: float  # worst sample availability inside, 0..1 (nan without samples)
    min_usable: int
    note: str = ""
    pack: PackState | None = None
    qa_verdict: str = ""  # "ready" / "needs work" / "" when there is no QA report
    qa_reasons: list[str] = field(default_factory=list)

    @property
    def length_m(self) -> float:
        return self.end_m - self.start_m

    @property
    def estimator(self) -> str:
        """Autoware's pose estimator for this stretch: eagleye (GNSS/INS) or yabloc (camera)."""
        return "yabloc" if self.mode == "visual" else "eagleye"

    def properties(self) -> dict:
        """The attribute row every vector format writes (GeoPackage, GeoJSON, KML, CSV)."""
        pack = self.pack
        return {
            "id": self.id, "kind": self.kind, "mode": self.mode, "source": self.source,
            "start_m": round(self.start_m, 2), "end_m": round(self.end_m, 2), "length_m": round(self.length_m, 2),
            "availability": None if math.isnan(self.availability) else round(self.availability, 4),
            "min_usable": self.min_usable,
            "map_pack": pack.path if pack else "",
            "map_pack_status": (pack.status + (f": {pack.detail}" if pack.detail else "")) if pack else "",
            "qa_verdict": self.qa_verdict,
            "qa_reasons": "; ".join(self.qa_reasons),
            "note": self.note,
        }


def run_hint(project_root: Path) -> str:
    """The project folder as the user would type it in a command."""
    import os

    rel = os.path.relpath(project_root)
    return rel if not rel.startswith("..") else str(project_root)


class ExportContext:
    """The project being exported and everything derived from it, computed lazily."""

    def __init__(self, project, warnings: list[str] | None = None):
        self.project = project
        self.warnings: list[str] = warnings if warnings is not None else []

    @property
    def root(self) -> Path:
        return self.project.root

    @property
    def crs(self) -> str:
        return self.project.model.crs

    @property
    def shown(self) -> str:
        return run_hint(self.root)

    # -- forecast and route ------------------------------------------------------------------
    @cached_property
    def forecast(self):
        from geoloc_studio.forecast import load_cached

        result = load_cached(self.project)
        if result is None:
            cached = (self.root / "cache" / "forecast.npz").exists()
            why = "the cached forecast is out of date (inputs or settings changed)" if cached else "no forecast yet"
            raise MissingInput(f"{self.project.file}: {why}; run `geoloc-studio forecast {self.shown}` first")
        return result

    @cached_property
    def route_xy_m(self) -> np.ndarray:
        from geoloc_studio.route import read_route

        route = self.project.model.inputs.route
        return read_route(self.project.resolve(route.path), route.layer, self.crs).xy_m

    @cached_property
    def route_vertex_m(self) -> np.ndarray:
        from geoloc_studio.route.geometry import vertex_chainage_m

        return vertex_chainage_m(self.route_xy_m)

    @property
    def route_length_m(self) -> float:
        return float(self.route_vertex_m[-1])

    def route_piece(self, start_m: float, end_m: float, step_m: float | None = None) -> np.ndarray:
        """The route polyline from chainage ``start_m`` to ``end_m``: (k, 2), every vertex kept."""
        v = self.route_vertex_m
        start_m, end_m = max(0.0, start_m), min(self.route_length_m, end_m)
        inner = np.flatnonzero((v > start_m) & (v < end_m))
        along = np.concatenate([[start_m], v[inner], [end_m]])
        if step_m:
            along = np.union1d(along, np.arange(start_m, end_m, step_m))
        return np.column_stack([np.interp(along, v, self.route_xy_m[:, 0]), np.interp(along, v, self.route_xy_m[:, 1])])

    def ground_at(self, chainage_m: np.ndarray) -> np.ndarray:
        """Ground height (project vertical datum) under the route at ``chainage_m``, from the forecast."""
        f = self.forecast
        return np.interp(chainage_m, f.chainage_m, f.ground_m)

    def chainage_of(self, xy_m: np.ndarray) -> np.ndarray:
        from geoloc_studio.route.geometry import project_onto_route

        return project_onto_route(xy_m, self.route_xy_m).chainage_m

    # -- the mode layer ----------------------------------------------------------------------
    @cached_property
    def stretches(self) -> list[Stretch]:
        """Project segments and the GNSS stretches between them, covering the route end to end."""
        f = self.forecast
        length = self.route_length_m
        segments = sorted(self.project.model.segments, key=lambda s: s.start_m)
        out: list[Stretch] = []
        cursor, gap_no = 0.0, 0

        def numbers(a: float, b: float) -> tuple[float, int]:
            inside = (f.chainage_m >= a) & (f.chainage_m <= b)
            if not inside.any():
                inside = np.arange(f.n_samples) == f.sample_at((a + b) / 2)
            return float(f.availability[inside].min()), int(f.min_usable[inside].min())

        def gnss_until(end: float) -> None:
            nonlocal cursor, gap_no
            if end - cursor > 0.01:
                gap_no += 1
                out.append(Stretch(f"gnss-{gap_no:03d}", "gnss-stretch", "gnss", "between segments", cursor, end,
                                   *numbers(cursor, end)))

        for s in segments:
            start, end = max(0.0, s.start_m), min(length, s.end_m)
            if end <= start:
                self.warnings.append(f"segment {s.id} ({s.start_m:g}-{s.end_m:g} m) lies beyond the route's "
                                     f"{length:.1f} m; left out")
                continue
            gnss_until(start)
            out.append(Stretch(s.id, "segment", s.mode, s.source, start, end, *numbers(start, end), note=s.note))
            cursor = end
        gnss_until(length)
        for st in out:
            if st.mode == "visual":
                st.pack = self.pack_state(st)
        self._attach_qa(out)
        return out

    # -- map packs ---------------------------------------------------------------------------
    def pack_dir(self, segment_id: str) -> Path:
        # an id edited into "../x" or "/x" must not reach outside maps/ (a symlinked pack folder may)
        if segment_id in (".", "..") or Path(segment_id).name != segment_id or "\\" in segment_id:
            raise InputError(f"{self.project.file}: segment id {segment_id!r} is not a plain name", self.project.file)
        return self.root / "maps" / segment_id

    def pack_state(self, st: Stretch) -> PackState:
        from geoloc_studio.qa.packs import built_for_segment, open_verified

        path = self.pack_dir(st.id)
        rel = f"maps/{st.id}"  # as the bundle and the layers name it, even when maps/<id> is a symlink
        mfile = path / "manifest.json"
        if not mfile.is_file():
            return PackState(rel, "missing", self.build_hint(st.id))
        pack, error = open_verified(path, self.root)
        if pack is None:
            return PackState(rel, "corrupt", f"{error}; rebuild: {self.build_hint(st.id)}")
        m = pack.manifest
        sha = sha256_file(mfile)
        try:
            int(m["counts"]["points"]), int(m["bytes"]["total"])
        except (KeyError, TypeError, ValueError):
            return PackState(rel, "corrupt", f"{rel}/manifest.json lacks counts.points or bytes.total; rebuild: "
                                             f"{self.build_hint(st.id)}")
        built = m.get("segment") or {}
        if not built_for_segment(m, st.start_m, st.end_m):
            return PackState(rel, "stale", f"built for {built.get('start_m')}-{built.get('end_m')} m, the segment is "
                                           f"now {st.start_m:g}-{st.end_m:g} m; rebuild: {self.build_hint(st.id)}",
                             m, sha)
        if m.get("crs") != self.crs:
            return PackState(rel, "stale", f"built in {m.get('crs')}, the project is in {self.crs}", m, sha)
        return PackState(rel, "verified", "", m, sha)

    def build_hint(self, segment_id: str) -> str:
        """What to run to build a segment's pack: build-map with the drive that covers it, if any does."""
        drive = self.covering_drive.get(segment_id)
        command = f"geoloc-studio build-map {self.shown} --segment {segment_id} --drive {drive or '<drive>'}"
        if drive is not None:
            return f"run `{command}`"
        names = ", ".join(d.name for d in self.project.model.inputs.drives) or "none"
        return (f"run `{command}` with a drive over it (the project's drives, {names}, do not cover it; "
                f"add one with `geoloc-studio drive add {self.shown} FILE.mcap`)")

    @cached_property
    def covering_drive(self) -> dict[str, str]:
        """Segment id -> the first project drive whose frames cover it (``best_drive_for``)."""
        from geoloc_studio.drives.project_drives import best_drive_for, segment_coverage

        visual = [s for s in self.project.model.segments if s.mode == "visual"]
        try:
            rows = segment_coverage(self.drives, visual, self.project.model.forecast.margin_m)
        except GeolocError:
            return {}
        order = [d.name for d in self.project.model.inputs.drives]
        return {s.id: d for s in visual if (d := best_drive_for(s.id, rows, order)) is not None}

    def pack_problems(self) -> list[str]:
        """One line per visual segment whose pack cannot be exported, with what to run."""
        return [f"segment {s.id}: map pack {s.pack.status}: {s.pack.detail}"
                for s in self.stretches if s.mode == "visual" and not s.pack.usable]

    def exportable_packs(self) -> list[Stretch]:
        return [s for s in self.stretches if s.mode == "visual" and s.pack.usable]

    # -- QA ----------------------------------------------------------------------------------
    @cached_property
    def qa_report_path(self) -> Path:
        return self.root / QA_REPORT

    @cached_property
    def qa_report(self) -> dict | None:
        """PROJECT/qa/report.json when `geoloc-studio qa` wrote one; None when absent."""
        path = self.qa_report_path
        if not path.is_file():
            return None
        try:
            report = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise InputError(f"{path}: not a readable QA report ({exc}); run `geoloc-studio qa {self.shown}` again",
                             path) from None
        if not isinstance(report, dict) or not isinstance(report.get("segments"), list):
            raise InputError(f"{path}: not a QA report (no 'segments' list); run `geoloc-studio qa {self.shown}` again",
                             path)
        return report

    def _attach_qa(self, stretches: list[Stretch]) -> None:
        report = self.qa_report
        if report is None:
            return
        by_id = {str(s.get("id")): s for s in report["segments"] if isinstance(s, dict)}
        for st in stretches:
            entry = by_id.get(st.id)
            if st.kind != "segment" or entry is None:
                continue
            st.qa_verdict = str(entry.get("verdict", ""))
            reasons = entry.get("reasons") or []
            st.qa_reasons = [str(r) for r in reasons] if isinstance(reasons, list) else [str(reasons)]
            # `geoloc-studio qa` records the pack it checked under "map_pack" (its manifest's created_utc)
            recorded = entry.get("map_pack")
            checked = recorded.get("created_utc") if isinstance(recorded, dict) else None
            current = (st.pack.manifest or {}).get("created_utc") if st.pack else None
            if checked and current and checked != current:
                st.qa_verdict = "stale"
                st.qa_reasons = [f"the map pack was rebuilt ({current}) after the QA report checked it ({checked}); "
                                 f"run `geoloc-studio qa {self.shown}` again"]
        missing = [st.id for st in stretches if st.mode == "visual" and st.id not in by_id]
        if missing:
            self.warnings.append(f"the QA report has no entry for {', '.join(missing)}; "
                                 f"run `geoloc-studio qa {self.shown}` again")

    # -- drives ------------------------------------------------------------------------------
    @cached_property
    def drives(self) -> list:
        from geoloc_studio.drives.project_drives import inspect_project_drives

        drives = inspect_project_drives(self.project, self.route_xy_m)
        for d in drives:
            if d.error:
                self.warnings.append(f"drive {d.name}: {d.error} (left out of the drives layer)")
        return drives
