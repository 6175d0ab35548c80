"""A drive's GNSS track against the route: chainage and lateral offset; which segments it covers.

Matching projects every fix onto the nearest point of the route polyline (exact
point-to-segment projection among the nearest segments), so it works on curves and corners.
Frames are placed on the route as a map build places them: the chainage of the good (RTK-grade)
fixes interpolated in time, which bridges the GNSS-denied stretches where the drive is needed most.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from geoloc_studio.drives.info import DriveTrack, scan_drive
from geoloc_studio.fsutil import atomic_write_text
from geoloc_studio.route.geometry import RouteProjection, project_onto_route


@dataclass
class SegmentCoverage:
    segment_id: str
    start_m: float
    end_m: float
    drive: str
    frames: int  # frames whose position falls in [start - margin, end + margin]
    covered_share: float  # share of that interval within 2 m of a frame
    covered: bool  # covered_share >= 0.95


def track_chainage(track: DriveTrack, route_xy_m: np.ndarray, crs: str,
                   offset_s: float = 0.0) -> tuple[np.ndarray, RouteProjection, np.ndarray]:
    """Chainage of every frame (NaN where a map build cannot place it), the fixes' match, good mask.

    Frames are placed exactly as the build's keyframes place them (route.geometry's
    ``place_in_time`` from the fixes ``good_fixes`` keeps at ``PLACE_MAX_SIGMA_H_M`` within
    ``PLACE_MAX_LATERAL_M``, as ``mapping.gnss_time.place_frames`` does), so the coverage a user sees
    is what a build of the segment can then use. ``offset_s``: the receiver's time offset
    (``[mapping] gnss_time_offset_s``).
    """
    from pyproj import Transformer

    from geoloc_studio.route.geometry import (
        PLACE_MAX_FIX_GAP_S,
        PLACE_MAX_LATERAL_M,
        PLACE_MAX_SIGMA_H_M,
        good_fixes,
        place_in_time,
    )

    tr = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    ok = (track.status >= 0) & np.isfinite(track.lat_deg) & np.isfinite(track.lon_deg)
    x, y = tr.transform(np.where(ok, track.lon_deg, 0.0), np.where(ok, track.lat_deg, 0.0))
    m = project_onto_route(np.column_stack([x, y]), route_xy_m)
    good = ok & good_fixes(track.status, track.sigma_h_m, PLACE_MAX_SIGMA_H_M) & (m.distance_m <= PLACE_MAX_LATERAL_M)
    if good.sum() < 2 or len(track.frame_stamp_ns) == 0:
        return np.full(len(track.frame_stamp_ns), np.nan), m, good
    ch, inside, _ = place_in_time(track.frame_stamp_ns.astype(np.float64) * 1e-9 + offset_s,
                                  track.fix_stamp_ns[good].astype(np.float64) * 1e-9, m.chainage_m[good],
                                  PLACE_MAX_FIX_GAP_S)
    return np.where(inside, ch, np.nan), m, good


def coverage_for(frame_chainage_m: np.ndarray, segments, drive: str, margin_m: float) -> list[SegmentCoverage]:
    out = []
    fc = frame_chainage_m[np.isfinite(frame_chainage_m)]
    for seg in segments:
        lo, hi = seg.start_m - margin_m, seg.end_m + margin_m
        inside = fc[(fc >= lo) & (fc <= hi)]
        grid = np.arange(lo, hi + 1e-9, 1.0)
        share = 0.0
        if len(inside):
            f = np.sort(inside)
            i = np.clip(np.searchsorted(f, grid), 1, len(f) - 1) if len(f) > 1 else np.zeros(len(grid), int)
            gap = np.minimum(np.abs(grid - f[i - 1 if len(f) > 1 else i]), np.abs(grid - f[i]))
            share = float((gap <= 2.0).mean())
        out.append(SegmentCoverage(seg.id, float(seg.start_m), float(seg.end_m), drive, int(len(inside)),
                                   round(share, 4), share >= 0.95))
    return out


def drive_cache_path(project, name: str) -> Path:
    return project.cache_dir / "drives" / f"{name}.json"


def project_coverage(project, margin_m: float | None = None, progress=None) -> list[SegmentCoverage]:
    """For every drive of the project and every segment: frames and covered share (with margin).

    Scans each drive once; the frame chainages are cached in ``cache/drives/NAME.json`` keyed by
    the file's size and modification time.
    """
    from geoloc_studio.route import read_route

    model = project.model
    margin = model.forecast.margin_m if margin_m is None else margin_m
    route = read_route(project.resolve(model.inputs.route.path), model.inputs.route.layer, model.crs)
    segments = project_segments(project)
    rows: list[SegmentCoverage] = []
    for i, d in enumerate(model.inputs.drives):
        if progress:
            progress(i / max(len(model.inputs.drives), 1), f"drive {d.name}")
        ch = drive_frame_chainage(project, d, route.xy_m)
        rows += coverage_for(ch, segments, d.name, margin)
    return rows


def project_segments(project) -> list:
    """The project's segments; before any are saved, the cached forecast's proposals."""
    if project.model.segments:
        return list(project.model.segments)
    from geoloc_studio.forecast.pipeline import load_cached

    cached = load_cached(project)
    return list(cached.segments) if cached is not None else []


def drive_frame_chainage(project, drive, route_xy_m: np.ndarray) -> np.ndarray:
    """Route chainage of each decodable frame of a project drive (cached)."""
    path = project.resolve(drive.path)
    st = path.stat()
    offset_s = project.model.mapping.gnss_time_offset_s
    key = {"size": st.st_size, "mtime_ns": st.st_mtime_ns, "topics": drive.topics,
           "route": float(np.round(np.sum(route_xy_m), 3)), "placement": 2, "gnss_time_offset_s": offset_s}
    cache = drive_cache_path(project, drive.name)
    if cache.exists():
        try:
            doc = json.loads(cache.read_text())
            if doc.get("key") == key:
                return np.asarray(doc["frame_chainage_m"], float)
        except (OSError, ValueError, KeyError):
            pass
    _, track = scan_drive(path, drive.topics or None, check_images=False)
    ch, m, good = track_chainage(track, route_xy_m, project.model.crs, offset_s)
    doc = {"key": key, "frame_chainage_m": [None if not np.isfinite(v) else round(float(v), 2) for v in ch],
           "fix_chainage_m": [round(float(v), 2) for v in m.chainage_m],
           "fix_lateral_m": [round(float(v), 2) for v in m.lateral_m], "fix_good": good.astype(int).tolist()}
    atomic_write_text(cache, json.dumps(doc))
    return np.asarray([np.nan if v is None else v for v in doc["frame_chainage_m"]], float)


def format_coverage(rows: list[SegmentCoverage]) -> str:
    if not rows:
        return "no segments or no drives"
    lines = [f"{'segment':<9} {'start_m':>8} {'end_m':>8}  {'drive':<16} {'frames':>6} {'covered':>8}"]
    for r in rows:
        lines.append(f"{r.segment_id:<9} {r.start_m:>8.1f} {r.end_m:>8.1f}  {r.drive:<16} {r.frames:>6} "
                     f"{r.covered_share * 100:>7.1f}%" + ("" if r.covered else "  (partial)" if r.frames else ""))
    return "\n".join(lines)


def coverage_dicts(rows: list[SegmentCoverage]) -> list[dict]:
    return [asdict(r) for r in rows]
