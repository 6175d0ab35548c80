"""Relocalisation evidence for a segment, from the runs ``geoloc-studio relocalise`` saved.

A run counts only when it was made against the pack as it is now (not stale) and with a drive
other than the one the pack was built from. Position errors are reported only against a usable
reference: the run's reference trajectory file, or else the drive's own fixes where they are
RTK with a tight covariance; never against the poor GNSS of a canyon.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from geoloc_studio.qa.config import QaConfig
from geoloc_studio.qa.coverage import chainage_coverage
from geoloc_studio.qa.drivefixes import DriveFixes


@dataclass
class RelocEvidence:
    status: str  # "ok", "missing", "stale", "own-drive", "unreadable"
    message: str
    drive: str | None = None
    run_file: str | None = None
    created_utc: str | None = None
    stale_runs: list[str] = field(default_factory=list)  # drives whose saved run predates the pack
    own_drive_runs: list[str] = field(default_factory=list)
    tried: int = 0
    relocalised: int = 0
    success_rate: float | None = None
    tried_coverage: float | None = None  # share of the segment within the coverage radius of a tried frame
    reference: dict = field(default_factory=dict)  # kind: file | drive-gnss | none; source; frames; note
    errors: dict | None = None  # median_m, p95_m, max_m, median_h_m, p95_h_m (None: not measured)
    gnss_reference_frames: int | None = None  # tried frames with a usable (RTK, tight) drive fix
    failed: list[dict] = field(default_factory=list)  # stamp_s, chainage_m, matches, inliers
    longest_failed_m: float = 0.0  # chainage span of the longest run of consecutive failures
    mean_ms: float | None = None
    frames: dict = field(default_factory=dict, repr=False)  # arrays for the plot: chainage_m, success, error_m

    def to_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != "frames"}
        d["frames"] = {k: [None if isinstance(x, float) and not math.isfinite(x) else x for x in np.asarray(v).tolist()]
                       for k, v in self.frames.items()}
        return d


def _pick(runs: list[dict], drive: str | None, source_drive: str | None) -> tuple[dict | None, list[str], list[str]]:
    stale = [str(r.get("drive")) for r in runs if r.get("stale")]
    own = [str(r.get("drive")) for r in runs if not r.get("stale") and r.get("drive") == source_drive]
    usable = [r for r in runs if not r.get("stale") and isinstance(r.get("drive"), str) and r["drive"] != source_drive
              and (drive is None or r["drive"] == drive)]
    return (usable[0] if usable else None), stale, own


def relocalisation_evidence(project, segment, source_drive: str | None, drive: str | None, route_xy_m: np.ndarray,
                            route_chainage_m: np.ndarray, fixes_of, config: QaConfig) -> RelocEvidence:
    """The evidence of the newest usable saved run (of ``drive`` when given).

    ``fixes_of(name)`` returns the :class:`DriveFixes` of a project drive, or None when the drive
    cannot be read.
    """
    from geoloc_studio.errors import InputError
    from geoloc_studio.mapping.relocalise import run_path, saved_runs

    rel = project.relative(run_path(project, segment.id, drive or "DRIVE"))
    cmd = f"geoloc-studio relocalise {project.root} --segment {segment.id} --drive {drive or 'DRIVE'}"
    try:
        runs = saved_runs(project, segment.id)
    except InputError as exc:
        return RelocEvidence("unreadable", str(exc).replace(f"{project.root}/", ""), drive)
    run, stale, own = _pick(runs, drive, source_drive)
    if run is None:
        if drive is not None and drive in stale:
            status, msg = "stale", (f"the saved run of drive '{drive}' was made against an earlier build of the pack: "
                                    f"not evidence; run `{cmd}` again")
        elif drive is not None and drive == source_drive and drive in own:
            status, msg = "own-drive", (f"drive '{drive}' is the one the pack was built from: relocalising it proves "
                                        f"nothing; relocalise another drive")
        elif drive is not None:
            status, msg = "missing", f"no saved relocalisation of drive '{drive}' ({rel}): run `{cmd}`"
        elif stale:
            status, msg = "stale", (f"the saved runs ({', '.join(stale)}) were made against an earlier build of the "
                                    f"pack: not evidence; run `{cmd}` again")
        elif own:
            status, msg = "own-drive", (f"only the pack's own drive ({', '.join(own)}) was relocalised: relocalise "
                                        f"another drive (`{cmd}`)")
        else:
            status, msg = "missing", f"no saved relocalisation run: run `{cmd}` with a drive other than the mapping one"
        return RelocEvidence(status, msg, drive, stale_runs=stale, own_drive_runs=own)

    try:
        return _evidence(project, segment, run, stale, own, route_xy_m, route_chainage_m, fixes_of, config)
    except (KeyError, TypeError, ValueError) as exc:
        path = project.relative(run_path(project, segment.id, run["drive"]))
        return RelocEvidence("unreadable", f"{path}: not a relocalisation result this version reads "
                                           f"({type(exc).__name__}: {exc}); run `{cmd}` again", run["drive"],
                             stale_runs=stale, own_drive_runs=own)


def _evidence(project, segment, run: dict, stale: list[str], own: list[str], route_xy_m: np.ndarray,
              route_chainage_m: np.ndarray, fixes_of, config: QaConfig) -> RelocEvidence:
    from geoloc_studio.mapping.relocalise import run_path

    frames = run["frames"]
    ev = RelocEvidence("ok", "", run["drive"], project.relative(run_path(project, segment.id, run["drive"])),
                       run.get("created_utc"), stale, own)
    stamps = np.array([float(f["stamp_s"]) for f in frames])
    ok = np.array([bool(f["success"]) for f in frames], bool)
    pose = np.array([[_num(f.get("x_m")), _num(f.get("y_m"))] for f in frames]).reshape(-1, 2)
    fixes: DriveFixes | None = fixes_of(run["drive"])
    chain = _frame_chainage(stamps, ok, pose, fixes, route_xy_m, route_chainage_m)
    ev.tried, ev.relocalised = len(frames), int(ok.sum())
    ev.success_rate = ev.relocalised / ev.tried if ev.tried else 0.0
    ms = [_num(f.get("ms")) for f in frames]
    ev.mean_ms = float(np.nanmean(ms)) if np.isfinite(ms).any() else None
    ev.tried_coverage = chainage_coverage(chain, segment.start_m, segment.end_m, config.coverage_radius_m).share
    ev.failed = [{"stamp_s": round(float(stamps[i]), 3), "chainage_m": _round(chain[i]),
                  "matches": int(frames[i].get("matches", 0)), "inliers": int(frames[i].get("inliers", 0))}
                 for i in np.flatnonzero(~ok)]
    ev.longest_failed_m = _longest_failed_m(stamps, ok, chain)

    err3 = np.array([_num(f.get("error_m")) for f in frames])
    errh = np.array([_num(f.get("error_h_m")) for f in frames])
    gnss_err = np.full(len(frames), np.nan)
    if fixes is not None and len(fixes.stamp_s):
        use = fixes.usable_reference(config)
        j = nearest_index(fixes.stamp_s, stamps)
        near = (np.abs(fixes.stamp_s[j] - stamps) <= config.reference_max_dt_s) & use[j]
        ev.gnss_reference_frames = int(near.sum())
        good = near & ok
        gnss_err[good] = np.hypot(pose[good, 0] - fixes.x_m[j[good]], pose[good, 1] - fixes.y_m[j[good]])
    have_file = run.get("reference") is not None
    gnss_note = (f"{ev.gnss_reference_frames} of {ev.tried} tried frames have a drive fix usable as a reference "
                 f"(RTK, sigma <= {config.reference_max_sigma_h_m:g} m, within {config.reference_max_dt_s:g} s)"
                 if ev.gnss_reference_frames is not None else "the drive's fixes cannot be read")
    n_file = int(np.isfinite(err3[ok]).sum())
    n_gnss = int(np.isfinite(gnss_err).sum())
    if have_file and n_file >= config.min_reference_frames:
        ev.reference = {"kind": "file", "source": run["reference"], "frames": n_file,
                        "note": f"errors against the reference trajectory {run['reference']}; {gnss_note}"}
        ev.errors = _stats(err3[ok], errh[ok])
        errors_plot = err3
    elif n_gnss >= config.min_reference_frames:
        ev.reference = {"kind": "drive-gnss", "source": f"drive '{run['drive']}' fixes", "frames": n_gnss,
                        "note": f"horizontal errors against the drive's own RTK fixes; {gnss_note}"}
        ev.errors = _stats(None, gnss_err[np.isfinite(gnss_err)])
        errors_plot = gnss_err
    else:
        why = f"the drive's GNSS is poor here: {gnss_note}" if ev.gnss_reference_frames is not None else gnss_note
        if have_file:
            why = f"the reference file {run['reference']} covers only {n_file} relocalised frames; " + why
        ev.reference = {"kind": "none", "source": None, "frames": max(n_file, n_gnss),
                        "note": f"no usable reference, so no position error is given: {why}"}
        errors_plot = np.full(len(frames), np.nan)
    ev.frames = {"stamp_s": stamps, "chainage_m": chain, "success": ok, "error_m": errors_plot}
    return ev


def nearest_index(sorted_t: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Index of the value of ``sorted_t`` nearest to each ``t``."""
    if len(sorted_t) < 2:
        return np.zeros(len(t), int)
    i = np.clip(np.searchsorted(sorted_t, t), 1, len(sorted_t) - 1)
    return np.where(np.abs(sorted_t[i - 1] - t) <= np.abs(sorted_t[i] - t), i - 1, i)


def _num(v) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def _round(v: float) -> float | None:
    return round(float(v), 2) if math.isfinite(v) else None


def _stats(err3: np.ndarray | None, errh: np.ndarray) -> dict:
    out = {}
    if err3 is not None:
        e = err3[np.isfinite(err3)]
        out.update(median_m=float(np.median(e)), p95_m=float(np.percentile(e, 95)), max_m=float(e.max()))
    h = errh[np.isfinite(errh)]
    if len(h):
        out.update(median_h_m=float(np.median(h)), p95_h_m=float(np.percentile(h, 95)), max_h_m=float(h.max()))
    return out


def _frame_chainage(stamps: np.ndarray, ok: np.ndarray, pose_xy: np.ndarray, fixes: DriveFixes | None,
                    route_xy_m: np.ndarray, route_chainage_m: np.ndarray) -> np.ndarray:
    """A relocalised frame at its pose's projection on the route; a lost one where the drive's fixes
    put it in time, or else between the relocalised frames either side of it."""
    from geoloc_studio.route.geometry import project_onto_route

    chain = np.full(len(stamps), np.nan)
    good = ok & np.all(np.isfinite(pose_xy), axis=1)
    if good.any():
        chain[good] = project_onto_route(pose_xy[good], route_xy_m, route_chainage_m).chainage_m
    lost = ~good
    if lost.any() and fixes is not None:
        have = np.isfinite(fixes.chainage_m)
        if have.sum() >= 2:
            chain[lost] = np.interp(stamps[lost], fixes.stamp_s[have], fixes.chainage_m[have], left=np.nan, right=np.nan)
    still = ~np.isfinite(chain)
    if still.any() and good.sum() >= 2:
        chain[still] = np.interp(stamps[still], stamps[good], chain[good], left=np.nan, right=np.nan)
    return chain


def _longest_failed_m(stamps: np.ndarray, ok: np.ndarray, chain: np.ndarray) -> float:
    from geoloc_studio.qa.coverage import runs

    order = np.argsort(stamps, kind="stable")
    best = 0.0
    for a, b in runs(~ok[order]):
        # the stretch a run of lost frames spans: from the last good frame before it to the first after
        lo, hi = max(a - 1, 0), min(b + 1, len(order) - 1)
        c = chain[order[lo:hi + 1]]
        c = c[np.isfinite(c)]
        if len(c):
            best = max(best, float(c.max() - c.min()))
    return best
