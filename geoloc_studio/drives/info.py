"""Drive inspection: one streaming pass that summarises channels, images, GNSS quality and damage."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from geoloc_studio.drives.odometry import MAX_GAP_S, odometry_track
from geoloc_studio.drives.reader import CameraInfoMsg, DriveReader, GnssMsg, ImageMsg, ImuMsg, OdometryMsg

STATUS_NAMES = {-1: "no fix", 0: "fix", 1: "SBAS/float", 2: "GBAS/RTK"}


@dataclass
class DriveTrack:
    """The drive's GNSS fixes and frame times, enough for route matching and coverage."""

    fix_stamp_ns: np.ndarray  # (n,) int64
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    status: np.ndarray  # (n,) int
    sigma_h_m: np.ndarray
    frame_stamp_ns: np.ndarray  # (m,) int64, decodable frames only


@dataclass
class DriveInfo:
    path: str
    bytes: int
    channels: list[dict]
    topics: dict[str, str | None]  # role -> topic used
    start_utc: str | None
    end_utc: str | None
    duration_s: float
    image: dict  # count, decodable, width, height, format, rate_hz
    camera: dict | None  # width, height, fx, fy, cx, cy, distortion_model
    gnss: dict  # count, rate_hz, status histogram, median sigma per status
    warnings: list[str] = field(default_factory=list)
    has_summary: bool | None = None
    complete: bool = False
    # wheel odometry (OdometryTrack.summary() + median speed), None without an odometry topic
    odometry: dict | None = None
    imu: dict | None = None  # count, rate_hz

    def to_dict(self) -> dict:
        return asdict(self)


def _utc(ns: int | None) -> str | None:
    if ns is None:
        return None
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def scan_drive(path: str | Path, topics: dict[str, str] | None = None,
               check_images: bool = True) -> tuple[DriveInfo, DriveTrack]:
    """Read the whole drive once (streaming) and summarise it.

    ``check_images`` decodes every image (at 1/8 scale for JPEG/PNG, which is cheap) to count
    the ones that do not decode; otherwise only the first is decoded.
    """
    import cv2

    rd = DriveReader(path, topics)
    img_n = img_ok = 0
    img_w = img_h = 0
    img_fmt = Counter()
    frame_ns: list[int] = []
    cam: CameraInfoMsg | None = None
    fixes: list[GnssMsg] = []
    odo: list[OdometryMsg] = []
    imu_n = 0
    for m in rd.messages():
        if isinstance(m, ImageMsg):
            img_n += 1
            img_fmt[m.format] += 1
            ok = False
            if m.compressed and (check_images or not img_w):
                if img_w == 0:
                    a = m.decode()
                    ok = a is not None
                    if ok:
                        img_h, img_w = a.shape[:2]
                else:
                    ok = cv2.imdecode(np.frombuffer(m.data, np.uint8), cv2.IMREAD_REDUCED_GRAYSCALE_8) is not None
            elif m.compressed:
                ok = True
            else:
                ok = m.decode() is not None
                img_w, img_h = (m.width, m.height) if ok and not img_w else (img_w, img_h)
            if ok:
                img_ok += 1
                frame_ns.append(m.stamp_ns)
            else:
                st = next(s for s in rd.report.channels.values() if s.topic == m.topic)
                st.undecodable += 1
        elif isinstance(m, CameraInfoMsg):
            cam = cam or m
        elif isinstance(m, GnssMsg):
            fixes.append(m)
        elif isinstance(m, OdometryMsg):
            odo.append(m)
        elif isinstance(m, ImuMsg):
            imu_n += 1
    rep = rd.report
    warnings = list(rep.warnings)
    roles = {r: rd.topic_for(r) for r in ("image", "camera_info", "gnss", "imu", "odometry")}
    for role in ("image", "gnss", "camera_info", "imu", "odometry"):
        # odometry and IMU are optional: missing only when the project names a topic for them
        if roles[role] is None and (role in ("image", "gnss", "camera_info") or rd.topics_override.get(role)):
            want = rd.topics_override.get(role)
            warnings.append(f"{rd.path}: no {role} topic" + (f" (topic {want!r} not in the file)" if want else
                                                            " (no channel with a known schema)"))
    for st in rep.channels.values():
        if st.undecodable:
            warnings.append(f"{rd.path}: topic {st.topic}: {st.undecodable} of {st.count} messages do not decode")
        if st.implausible:
            warnings.append(f"{rd.path}: topic {st.topic}: {st.implausible} of {st.count} messages hold impossible "
                            f"values, ignored (first: {st.implausible_reason})")
        if st.non_monotonic:
            warnings.append(f"{rd.path}: topic {st.topic}: {st.non_monotonic} stamps go backwards")
        if st.log_time_stamps:
            warnings.append(f"{rd.path}: topic {st.topic}: {st.log_time_stamps} messages without a header stamp "
                            f"(log time used)")
    stamps = [s for st in rep.channels.values() for s in (st.first_stamp_ns, st.last_stamp_ns) if s is not None]
    t0, t1 = (min(stamps), max(stamps)) if stamps else (None, None)
    status = np.array([f.status for f in fixes], int)
    sig = np.array([f.sigma_h_m for f in fixes], float)
    hist = {STATUS_NAMES.get(int(s), str(s)): int((status == s).sum()) for s in sorted(set(status.tolist()))}
    med = {STATUS_NAMES.get(int(s), str(s)): float(np.nanmedian(sig[status == s]))
           for s in sorted(set(status.tolist())) if s >= 0 and np.isfinite(sig[status == s]).any()}
    img_st, odo_st, imu_st = (rd.channel_for(r) for r in ("image", "odometry", "imu"))
    track = odometry_track(odo, odo_st.schema) if odo_st is not None else None
    if odo_st is not None and track is None:
        warnings.append(f"{rd.path}: odometry topic {odo_st.topic}: {len(odo)} usable of {odo_st.count} messages, "
                        "too few to measure distance (build-map will not use it)")
    odometry = None
    if track is not None:
        odometry = track.summary() | {"speed_median_m_s": round(float(np.median([m.speed_m_s for m in odo])), 2)}
        if track.piece[-1] > 0:
            warnings.append(f"{rd.path}: odometry topic {track.topic}: {int(track.piece[-1])} gaps over "
                            f"{MAX_GAP_S:g} s; distances are not carried across them")
    gn_st = rd.channel_for("gnss")
    info = DriveInfo(
        path=str(rd.path), bytes=rd.path.stat().st_size,
        channels=[{"topic": s.topic, "schema": s.schema, "encoding": s.message_encoding, "role": s.role,
                   "messages": s.count, "rate_hz": round(s.rate_hz, 2), "undecodable": s.undecodable,
                   "non_monotonic": s.non_monotonic} for s in sorted(rep.channels.values(), key=lambda s: s.topic)],
        topics=roles, start_utc=_utc(t0), end_utc=_utc(t1), duration_s=((t1 - t0) / 1e9) if stamps else 0.0,
        image={"count": img_n, "decodable": img_ok, "width": img_w, "height": img_h,
               "format": img_fmt.most_common(1)[0][0] if img_fmt else None,
               "rate_hz": round(img_st.rate_hz, 2) if img_st else 0.0},
        camera=None if cam is None else {"width": cam.width, "height": cam.height, "fx": float(cam.K[0, 0]),
                                         "fy": float(cam.K[1, 1]), "cx": float(cam.K[0, 2]), "cy": float(cam.K[1, 2]),
                                         "distortion_model": cam.distortion_model},
        gnss={"count": len(fixes), "rate_hz": round(gn_st.rate_hz, 2) if gn_st else 0.0, "status": hist,
              "median_sigma_h_m": {k: round(v, 3) for k, v in med.items()}},
        warnings=warnings, has_summary=rep.has_summary, complete=rep.complete, odometry=odometry,
        imu={"count": imu_n, "rate_hz": round(imu_st.rate_hz, 2)} if imu_st is not None else None)
    track = DriveTrack(np.array([f.stamp_ns for f in fixes], np.int64), np.array([f.lat_deg for f in fixes]),
                       np.array([f.lon_deg for f in fixes]), status, sig, np.array(sorted(frame_ns), np.int64))
    return info, track


def drive_info(path: str | Path, topics: dict[str, str] | None = None) -> DriveInfo:
    """Summary of a drive (see :func:`scan_drive`)."""
    return scan_drive(path, topics)[0]


def format_info(info: DriveInfo) -> str:
    """Human-readable text of a :class:`DriveInfo`."""
    lines = [f"{info.path}  ({info.bytes / 1e6:.1f} MB)",
             f"  time      {info.start_utc} .. {info.end_utc}  ({info.duration_s:.1f} s)"]
    lines.append("  channels")
    w = max([len(c["topic"]) for c in info.channels] + [5])
    for c in info.channels:
        lines.append(f"    {c['topic']:<{w}}  {c['schema']:<32} {c['encoding']:<8} {c['messages']:>7} msgs "
                     f"{c['rate_hz']:>7.2f} Hz" + (f"  [{c['role']}]" if c["role"] else ""))
    im = info.image
    lines.append(f"  images    {im['count']} on {info.topics['image']}, {im['decodable']} decodable, "
                 f"{im['width']}x{im['height']} {im['format']}, {im['rate_hz']:.2f} Hz")
    if info.camera:
        c = info.camera
        lines.append(f"  camera    {c['width']}x{c['height']} fx={c['fx']:.1f} fy={c['fy']:.1f} cx={c['cx']:.1f} "
                     f"cy={c['cy']:.1f} {c['distortion_model']}")
    g = info.gnss
    hist = ", ".join(f"{k}: {v}" for k, v in g["status"].items())
    lines.append(f"  gnss      {g['count']} fixes on {info.topics['gnss']}, {g['rate_hz']:.2f} Hz; {hist}")
    if g["median_sigma_h_m"]:
        lines.append("  sigma_h   " + ", ".join(f"{k}: {v:.3f} m" for k, v in g["median_sigma_h_m"].items())
                     + " (median, from the covariances)")
    if info.imu:
        lines.append(f"  imu       {info.imu['count']} samples on {info.topics['imu']}, {info.imu['rate_hz']:.2f} Hz "
                     "(not used by the map build: no along-track distance from an IMU alone)")
    if info.odometry:
        o = info.odometry
        lines.append(f"  odometry  {o['messages']} messages on {o['topic']} ({o['schema']}), {o['rate_hz']:.2f} Hz, "
                     f"{o['travel_m']:.1f} m travelled, median speed {o['speed_median_m_s']:.2f} m/s"
                     + (" (from the pose: zero twists)" if o["from_pose"] else ""))
    else:
        lines.append("  odometry  none (optional: build-map then measures along-track distance from SfM and GNSS)")
    for wmsg in info.warnings:
        lines.append(f"  warning: {wmsg}")
    return "\n".join(lines)
