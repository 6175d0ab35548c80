"""A project's drives as the app and reports show them: what each file holds, its GNSS track in
the working CRS, the route chainage of its frames, and registering a new drive.

One streaming scan per drive file, cached in ``PROJECT/cache/drives/NAME.scan.npz`` keyed by the
file's path, size, modification time and topic overrides, so reopening a project reads no MCAP.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from geoloc_studio.drives.coverage import SegmentCoverage, coverage_for, track_chainage
from geoloc_studio.drives.info import STATUS_NAMES, DriveInfo, DriveTrack, scan_drive
from geoloc_studio.errors import InputError
from geoloc_studio.fsutil import atomic_write_bytes
from geoloc_studio.progress import Progress, check_cancel
from geoloc_studio.route.geometry import place_in_time, project_onto_route, vertex_chainage_m

SCAN_CACHE_VERSION = 2  # 2: DriveInfo.odometry and .imu
_TRACK_FIELDS = ("fix_stamp_ns", "lat_deg", "lon_deg", "status", "sigma_h_m", "frame_stamp_ns")


@dataclass
class ProjectDrive:
    """One ``[[inputs.drives]]`` entry and what its file holds (``info`` None when unreadable)."""

    name: str
    path: str  # as the project file stores it
    file: Path
    exists: bool
    bytes: int = 0
    info: DriveInfo | None = None
    # (n,) every GNSS message in the working CRS: the fix's position, or for a message without one
    # (no fix) where the drive was: on the route, at the chainage interpolated in time.
    fix_x_m: np.ndarray | None = None
    fix_y_m: np.ndarray | None = None
    fix_status: np.ndarray | None = None  # (n,) -1 no fix, 0 fix, 1 SBAS/float, 2 GBAS/RTK
    frame_chainage_m: np.ndarray | None = None  # (m,) route chainage of every frame (nan off the good fixes)
    error: str | None = None
    cached: bool = False  # read from the scan cache

    @property
    def frames(self) -> int:
        return int(self.info.image["decodable"]) if self.info else 0

    def status_shares(self) -> dict[str, float]:
        """Share of the fixes per status name (``STATUS_NAMES``), best status first."""
        if self.fix_status is None or not len(self.fix_status):
            return {}
        values, counts = np.unique(self.fix_status, return_counts=True)
        return {STATUS_NAMES.get(int(v), str(v)): float(c) / len(self.fix_status)
                for v, c in zip(values[::-1], counts[::-1])}


def missing_hint(project, name: str) -> str:
    """What to do about a drive whose file is missing: an installed plugin's hint (geoloc-samples knows
    how to regenerate its sample drives), else the general advice."""
    from geoloc_studio.plugins import drive_hints

    for hint in drive_hints():
        text = hint(project.root, name)
        if text:
            return text
    return "copy the recording there, or fix the path in project.toml"


def _scan_key(file: Path, topics: dict) -> str:
    st = file.stat()
    return json.dumps({"v": SCAN_CACHE_VERSION, "path": str(file), "size": st.st_size, "mtime_ns": st.st_mtime_ns,
                       "topics": dict(sorted(topics.items()))}, sort_keys=True)


def _cache_path(project, name: str) -> Path:
    return project.cache_dir / "drives" / f"{name}.scan.npz"


def _load_scan(path: Path, key: str) -> tuple[DriveInfo, DriveTrack] | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != key:
                return None
            info = DriveInfo(**json.loads(str(z["info"])))
            track = DriveTrack(*(z[f] for f in _TRACK_FIELDS))
    except (OSError, ValueError, KeyError, TypeError):
        return None  # absent or damaged: scanned again
    return info, track


def _save_scan(path: Path, key: str, info: DriveInfo, track: DriveTrack) -> None:
    buf = io.BytesIO()
    np.savez(buf, key=np.array(key), info=np.array(json.dumps(info.to_dict())),
             **{f: getattr(track, f) for f in _TRACK_FIELDS})
    atomic_write_bytes(path, buf.getvalue())


def scan_project_drive(project, drive) -> tuple[DriveInfo, DriveTrack, bool]:
    """Info and track of a project drive: from the cache while the file is unchanged, else one scan.

    Returns (info, track, cached). Raises ``InputError`` when the file is missing or unreadable.
    """
    file = project.resolve(drive.path)
    if not file.is_file():
        raise InputError(f"{file}: drive {drive.name!r} not found; {missing_hint(project, drive.name)}", file)
    key = _scan_key(file, drive.topics or {})
    cache = _cache_path(project, drive.name)
    hit = _load_scan(cache, key)
    if hit is not None:
        return (*hit, True)
    info, track = scan_drive(file, drive.topics or None, check_images=False)
    _save_scan(cache, key, info, track)
    return info, track, False


def inspect_project_drives(project, route_xy_m: np.ndarray | None = None,
                           progress: Progress | None = None,
                           cancel=None) -> list[ProjectDrive]:
    """Every drive of the project with its summary, track and frame chainage; never raises for a
    missing or broken file (the entry carries the ``error``).

    ``route_xy_m`` (working CRS) places the frames on the route; without it the route is read.
    """
    from pyproj import Transformer

    from geoloc_studio.errors import GeolocError

    drives = list(project.model.inputs.drives)
    if route_xy_m is None and drives:
        from geoloc_studio.route import read_route

        route = project.model.inputs.route
        route_xy_m = read_route(project.resolve(route.path), route.layer, project.model.crs).xy_m
    to_crs = Transformer.from_crs("EPSG:4326", project.model.crs, always_xy=True)
    out: list[ProjectDrive] = []
    for k, d in enumerate(drives):
        check_cancel(cancel, "reading the drives")
        file = project.resolve(d.path)
        entry = ProjectDrive(d.name, d.path, file, file.is_file())
        if progress:
            progress(k / len(drives), f"drive {d.name}: {'reading ' + d.path if entry.exists else 'missing'}")
        if not entry.exists:
            entry.error = f"{d.path} is missing; {missing_hint(project, d.name)}"
            out.append(entry)
            continue
        entry.bytes = file.stat().st_size
        try:
            info, track, entry.cached = scan_project_drive(project, d)
        except GeolocError as exc:
            entry.error = str(exc)
            out.append(entry)
            continue
        except Exception as exc:  # noqa: BLE001 -- any failure of one drive is shown on its row, not fatal
            entry.error = f"{d.path}: cannot read the drive ({type(exc).__name__}: {exc})"
            out.append(entry)
            continue
        entry.info = info
        ok = (track.status >= 0) & np.isfinite(track.lat_deg) & np.isfinite(track.lon_deg)
        x, y = to_crs.transform(np.where(ok, track.lon_deg, 0.0), np.where(ok, track.lat_deg, 0.0))
        entry.fix_x_m, entry.fix_y_m = _bridge_gaps(track.fix_stamp_ns, ok, np.asarray(x, float), np.asarray(y, float),
                                                    route_xy_m)
        entry.fix_status = np.asarray(track.status, np.int8)
        if route_xy_m is not None and len(track.lat_deg):
            entry.frame_chainage_m, _, _ = track_chainage(track, route_xy_m, project.model.crs,
                                                          project.model.mapping.gnss_time_offset_s)
        else:
            entry.frame_chainage_m = np.full(len(track.frame_stamp_ns), np.nan)
        out.append(entry)
    if progress:
        progress(1.0, f"{len(drives)} drive(s) read")
    return out


def _bridge_gaps(stamp_ns: np.ndarray, ok: np.ndarray, x_m: np.ndarray, y_m: np.ndarray,
                 route_xy_m: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Positions of the fixes; the ones without a position are put on the route, at the chainage
    interpolated in time between the positioned fixes either side (nan beyond the ends, or
    everywhere without a route)."""
    xs, ys = np.where(ok, x_m, np.nan), np.where(ok, y_m, np.nan)
    if ok.sum() < 2 or route_xy_m is None or ok.all():
        return xs, ys
    route = np.asarray(route_xy_m, float)
    along = vertex_chainage_m(route)
    chain = project_onto_route(np.column_stack([x_m[ok], y_m[ok]]), route).chainage_m
    t = stamp_ns.astype(np.float64)
    ch, inside, _ = place_in_time(t[~ok], t[ok], chain)
    ch = np.where(inside, ch, np.nan)
    xs[~ok] = np.interp(ch, along, route[:, 0])
    ys[~ok] = np.interp(ch, along, route[:, 1])
    return xs, ys


def segment_coverage(drives: list[ProjectDrive], segments, margin_m: float) -> list[SegmentCoverage]:
    """For every readable drive and every segment: frames inside it (with margin) and covered share."""
    rows: list[SegmentCoverage] = []
    for d in drives:
        if d.frame_chainage_m is not None:
            rows += coverage_for(d.frame_chainage_m, segments, d.name, margin_m)
    return rows


def best_drive_for(segment_id: str, rows: list[SegmentCoverage], order: list[str]) -> str | None:
    """The first drive (in project order) that covers the segment; else the one with most frames in it."""
    mine = {r.drive: r for r in rows if r.segment_id == segment_id}
    for name in order:
        if name in mine and mine[name].covered:
            return name
    with_frames = [r for r in mine.values() if r.frames > 0]
    return max(with_frames, key=lambda r: r.frames).drive if with_frames else None


def add_drive(project, file: str | Path, name: str | None = None,
              topics: dict[str, str] | None = None) -> tuple[object, DriveInfo]:
    """Record the MCAP ``file`` in ``project.model.inputs.drives`` (replacing a drive of the same
    name) after reading it once; the caller saves the project. Returns (DriveInput, DriveInfo).

    What ``geoloc-studio drive add`` does. The topics picked by schema (plus ``topics``
    overrides) are stored, so later reads need no detection.
    """
    from geoloc_studio.drives.info import drive_info
    from geoloc_studio.project import DriveInput
    from geoloc_studio.project.schema import ValidationError

    path = Path(file).expanduser().resolve()
    if not path.is_file():
        raise InputError(f"{path}: no such file", path)
    info = drive_info(path, topics or None)
    if info.topics.get("image") is None and info.topics.get("gnss") is None:
        raise InputError(f"{path}: no image and no GNSS topic: not a drive recording", path)
    if not name:
        import re

        # a file name is not a drive name: keep what the name pattern allows
        name = re.sub(r"-{2,}", "-", re.sub(r"[^A-Za-z0-9_-]+", "-", path.stem)).strip("-_")[:64] or "drive"
    try:
        entry = DriveInput(name=name, path=project.relative(path),
                           topics={r: t for r, t in info.topics.items() if t} | dict(topics or {}))
    except ValidationError as exc:
        raise InputError(f"drive name {name!r}: {exc.errors()[0]['msg']}", path) from None
    project.model.inputs.drives = [d for d in project.model.inputs.drives if d.name != name] + [entry]
    return entry, info
