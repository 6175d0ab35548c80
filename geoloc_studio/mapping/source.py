"""Adapters from a recorded drive (MCAP, via ``geoloc_studio.drives``) and a project to the
plain inputs of the mapping stages."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from geoloc_studio.errors import InputError
from geoloc_studio.fsutil import sha256_file
from geoloc_studio.mapping.frames import Camera, Frame, GnssFix, sigma_from_covariance


def read_drive(path: str | Path, crs: str, topics: dict[str, str] | None = None,
               geoid_height_m: float = 0.0) -> tuple[list[Frame], list[GnssFix], Camera]:
    """Frames (JPEG bytes kept encoded), GNSS fixes in ``crs`` and the camera of a drive.

    NavSatFix altitude is above the WGS84 ellipsoid; ``geoid_height_m`` (geoid above the
    ellipsoid, e.g. ~45.9 m in London) is subtracted so heights match the project's DSM.
    """
    from pyproj import Transformer

    from geoloc_studio.drives.reader import CameraInfoMsg, GnssMsg, ImageMsg, open_drive

    path = Path(path)
    reader = open_drive(path, topics)
    to_crs = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    frames: list[Frame] = []
    raw_fixes: list[GnssMsg] = []
    info: CameraInfoMsg | None = None
    for msg in reader.messages(("image", "camera_info", "gnss")):
        if isinstance(msg, ImageMsg):
            frames.append(Frame(msg.stamp_ns * 1e-9, msg.data if msg.compressed else msg.decode()))
        elif isinstance(msg, CameraInfoMsg):
            info = info or msg
        elif isinstance(msg, GnssMsg):
            raw_fixes.append(msg)
    damage = [w for w in reader.report.warnings if "truncated" in w or "damaged" in w]
    if damage:
        # Say it here: a map built from the part before the damage fails later in ways (too few
        # frames to georeference) that do not point at the file.
        raise InputError(f"{damage[0]}; {len(frames)} frames and {len(raw_fixes)} GNSS fixes were read before it. "
                         "Copy the recording again (a map is not built from a damaged drive)", path)
    if info is None:
        raise InputError(f"{path}: no CameraInfo/CameraCalibration message; the mapping needs the intrinsics", path)
    if np.any(np.abs(np.asarray(info.D, float)) > 1e-9) and info.distortion_model not in ("", "none"):
        raise InputError(f"{path}: camera has lens distortion ({info.distortion_model}); "
                         "map building expects rectified images", path)
    k = np.asarray(info.K, float).reshape(3, 3)
    camera = Camera(int(info.width), int(info.height), float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]))
    fixes = []
    if raw_fixes:
        lon = np.array([f.lon_deg for f in raw_fixes])
        lat = np.array([f.lat_deg for f in raw_fixes])
        x, y = to_crs.transform(lon, lat)
        for f, xi, yi in zip(raw_fixes, x, y):
            sh, sv = sigma_from_covariance(f.covariance_m2) if f.covariance_type else (math.nan, math.nan)
            status = f.status if np.isfinite(xi) and np.isfinite(yi) else -1
            fixes.append(GnssFix(f.stamp_ns * 1e-9, float(xi), float(yi), float(f.alt_m - geoid_height_m), int(status), sh, sv))
    return frames, fixes, camera


def read_odometry(path: str | Path, topics: dict[str, str] | None = None):
    """The drive's wheel odometry as a :class:`~geoloc_studio.drives.odometry.OdometryTrack`, or
    None when it has no odometry topic (optional: a drive without one builds as before).

    A topic named in ``topics["odometry"]`` that is not in the file, or an odometry topic whose
    messages do not decode or hold impossible values (fewer than two usable), is an ``InputError``
    naming the file: a build asked to use odometry must not quietly go without it.
    """
    from geoloc_studio.drives.odometry import odometry_track
    from geoloc_studio.drives.reader import OdometryMsg, open_drive

    path = Path(path)
    reader = open_drive(path, topics)
    msgs = [m for m in reader.messages(("odometry",)) if isinstance(m, OdometryMsg)]
    want = (topics or {}).get("odometry")
    st = reader.channel_for("odometry")
    if st is None:
        if want:
            raise InputError(f"{path}: odometry topic {want!r} is not in the file (topics: "
                             f"{', '.join(sorted(c.topic for c in reader.report.channels.values()))})", path)
        return None
    track = odometry_track(msgs, st.schema)
    if track is None:
        why = (f"{st.undecodable} do not decode as {st.schema or 'a known schema'}" if st.undecodable else
               f"{st.implausible} hold impossible values (first: {st.implausible_reason})" if st.implausible else
               "too few messages")
        raise InputError(f"{path}: odometry topic {st.topic}: {len(msgs)} usable of {st.count} messages ({why}); "
                         "fix the topic or build without odometry ([mapping] use_odometry = false, or --no-odometry)",
                         path)
    return track


def odometry_findings(project) -> list:
    """`check`'s findings on the drives' wheel odometry (``project.checks.Finding``): which topic a
    build will use and how much it covers, or that there is none (optional), or why it cannot."""
    from geoloc_studio.drives.odometry import MAX_GAP_S
    from geoloc_studio.errors import GeolocError
    from geoloc_studio.project.checks import Finding

    out = []
    use = project.model.mapping.use_odometry
    for d in project.model.inputs.drives:
        path = project.resolve(d.path)
        if not path.is_file():
            continue  # check_project reports the missing file
        try:
            track = read_odometry(path, d.topics or None)
        except GeolocError as exc:
            out.append(Finding("error" if use else "warning", "mapping", f"{d.name}: {exc}",
                               "fix inputs.drives.topics.odometry, or set [mapping] use_odometry = false"))
            continue
        if track is None:
            out.append(Finding("ok", "mapping", f"{d.name}: no wheel odometry topic (optional: along-track distance "
                                                "then rests on SfM, GNSS and the DSM's walls)"))
            continue
        o = track.summary()
        gaps = f", {o['pieces'] - 1} gaps over {MAX_GAP_S:g} s" if o["pieces"] > 1 else ""
        out.append(Finding("ok", "mapping", f"{d.name}: wheel odometry on {o['topic']} ({o['schema']}, "
                                            f"{o['rate_hz']:.0f} Hz, {o['travel_m']:.0f} m{gaps})"
                                            + ("" if use else "; not used: [mapping] use_odometry = false")))
    return out


def read_reference(path: str | Path) -> np.ndarray:
    """Reference camera centres from a ``t_s,x_m,y_m,z_m,...`` CSV (e.g. a drive's ``.gt.csv``;
    lines starting with ``#`` are comments): rows (stamp_s, x_m, y_m, z_m)."""
    path = Path(path)
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
        return np.array([[float(r["t_s"]), float(r["x_m"]), float(r["y_m"]), float(r["z_m"])] for r in rows]).reshape(-1, 4)
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"{path}: not a reference CSV with t_s,x_m,y_m,z_m columns ({exc})", path) from exc


def drive_source(project, drive_name: str) -> dict:
    """name, project-relative path and sha256 of a project drive."""
    drive = project.model.drive(drive_name)
    path = project.resolve(drive.path)
    if not path.is_file():
        raise InputError(f"{path}: drive '{drive_name}' not found", path)
    return {"name": drive.name, "path": drive.path, "sha256": sha256_file(path)}
