"""Sample drives of ``sample_projects/urban_canyon``: rendered camera, GNSS that follows the forecast, IMU.

Run ``python -m geoloc_samples.drives [PROJECT] [--quick] [--workers 2]`` (or
``geoloc-studio drive generate-sample [PROJECT]``). Deterministic (fixed seeds; the output does
not depend on the number of render processes). Writes into ``PROJECT/drives/`` and registers
each drive in ``project.toml`` as it is written:

- ``mapping.mcap`` — ROS 2 messages (sensor_msgs CompressedImage, CameraInfo, NavSatFix, Imu; nav_msgs
  Odometry at 50 Hz with a tyre-radius scale error, see ``geoloc_samples.odometry``),
  left lane, morning sun.
- ``qa.mcap`` — ROS 2, another lane (2.2 m to the right), afternoon light, some parked cars moved.
- ``clip_foxglove.mcap`` — a 60 m clip in Foxglove protobuf schemas (foxglove.CompressedImage,
  foxglove.CameraCalibration, foxglove.LocationFix), small enough to commit.
- ``<name>.gt.csv`` — ground-truth camera poses (product code never reads them).

GNSS and IMU cover the whole route at 10 Hz / 50 Hz; camera frames (10 Hz, JPEG) are rendered
where the visual maps need them: every visual segment of the project plus ``--frame-margin-m``
on both ends (windows that overlap are merged). GNSS quality at every fix is taken from the
forecast (``run_forecast``): usable satellites and PDOP at the nearest route sample and epoch
decide RTK / float / single fix / no fix, the noise level and multipath jumps, and the reported
covariance is the variance the error model actually draws from.

Camera: 640x480 pinhole fx = fy = 525, cx = 320, cy = 240, no distortion, 1.6 m above the
ground, looking along the direction of travel (OpenCV axes: x right, y down, z forward).
The ``.gt.csv`` rows are ``t_s`` (Unix seconds, the header stamp), the camera centre
``x_m, y_m, z_m`` (EPSG:27700 + ODN height) and ``qw, qx, qy, qz``: the rotation
world_from_cam (camera axes in world coordinates), and ``image`` = 1 where a frame exists.
NavSatFix altitude is the ODN height + 45.9 m (WGS84 ellipsoid, London, approximate).
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from geoloc_samples import DRIVE_NAMES
from geoloc_samples.city import load_buildings
from geoloc_samples.render import CAR_COLOURS, Lighting, StreetScene, Vehicle, cam_from_world, pinhole_K

GEOID_ODN_TO_WGS84_M = 45.9
CAMERA_HEIGHT_M = 1.6
ANTENNA_HEIGHT_M = 1.5
WIDTH, HEIGHT = 640, 480


@dataclass
class DriveSpec:
    name: str
    start_utc: datetime
    lane_offset_m: float  # lateral offset from the route centreline, + to the right of travel
    lighting: Lighting
    seed: int
    encoding: str = "ros2"
    cruise_m_s: float = 9.0
    chainage_window_m: tuple[float, float] | None = None  # only this stretch (clips)


def sun_azel_deg(t_utc: datetime, lon_deg: float, lat_deg: float) -> tuple[float, float]:
    """Approximate solar azimuth (clockwise from true north) and elevation, ~0.1 deg."""
    d = (t_utc - datetime(2000, 1, 1, 12, tzinfo=UTC)).total_seconds() / 86400.0
    g = math.radians(357.529 + 0.98560028 * d)
    q = 280.459 + 0.98564736 * d
    lam = math.radians(q + 1.915 * math.sin(g) + 0.020 * math.sin(2 * g))
    eps = math.radians(23.439 - 0.00000036 * d)
    ra = math.atan2(math.cos(eps) * math.sin(lam), math.cos(lam))
    dec = math.asin(math.sin(eps) * math.sin(lam))
    gmst_deg = (280.46061837 + 360.98564736629 * d) % 360.0
    ha = math.radians(gmst_deg + lon_deg) - ra
    lat = math.radians(lat_deg)
    el = math.asin(math.sin(lat) * math.sin(dec) + math.cos(lat) * math.cos(dec) * math.cos(ha))
    az = math.atan2(-math.sin(ha), math.tan(dec) * math.cos(lat) - math.sin(lat) * math.cos(ha))
    return math.degrees(az) % 360.0, math.degrees(el)


# ----------------------------------------------------------------------------- trajectory


def smooth_path(route_xy: np.ndarray, step_m: float = 0.5, sigma_m: float = 7.0) -> tuple[np.ndarray, np.ndarray]:
    """A drivable path along the route: densified, corners rounded by a Gaussian of ``sigma_m``.

    Returns (xy (n, 2), route chainage (n,)) of the path points.
    """
    from scipy.ndimage import gaussian_filter1d

    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route_xy, axis=0).T))])
    s = np.arange(0.0, cum[-1] + 1e-9, step_m)
    xy = np.stack([np.interp(s, cum, route_xy[:, 0]), np.interp(s, cum, route_xy[:, 1])], 1)
    sm = gaussian_filter1d(xy, sigma_m / step_m, axis=0, mode="nearest")
    return sm, s


def trajectory(route_xy: np.ndarray, spec: DriveSpec, rate_hz: float = 10.0) -> dict[str, np.ndarray]:
    """Time-stamped vehicle states along the route: positions, heading, speed, route chainage."""
    path, s_route = smooth_path(route_xy)
    d = np.gradient(path, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    normal = np.stack([d[:, 1], -d[:, 0]], 1)  # right of travel
    lane = path + normal * spec.lane_offset_m
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(lane, axis=0).T))])
    heading = np.unwrap(np.arctan2(d[:, 0], d[:, 1]))
    curv = np.abs(np.gradient(heading, arc))
    from scipy.ndimage import minimum_filter1d, uniform_filter1d

    # slow down for bends (lateral acceleration <= 1.5 m/s^2), smooth the speed profile
    v = np.minimum(spec.cruise_m_s, np.sqrt(1.5 / np.maximum(curv, 1e-6)))
    v = uniform_filter1d(minimum_filter1d(v, 80), 120)
    v = np.clip(v, 3.0, spec.cruise_m_s)
    if spec.chainage_window_m:
        lo, hi = spec.chainage_window_m
        keep = (s_route >= lo) & (s_route <= hi)
        lane, arc, heading, v, s_route = lane[keep], arc[keep] - arc[keep][0], heading[keep], v[keep], s_route[keep]
    t_of_arc = np.concatenate([[0.0], np.cumsum(np.diff(arc) / (0.5 * (v[1:] + v[:-1])))])
    t = np.arange(0.0, t_of_arc[-1], 1.0 / rate_hz)
    a = np.interp(t, t_of_arc, arc)
    out = {
        "t_s": t,
        "x_m": np.interp(a, arc, lane[:, 0]),
        "y_m": np.interp(a, arc, lane[:, 1]),
        "yaw_rad": np.interp(a, arc, heading),
        "speed_m_s": np.interp(a, arc, v),
        "chainage_m": np.interp(a, arc, s_route),
    }
    return out


# ----------------------------------------------------------------------------- GNSS


def gnss_fixes(traj: dict, forecast, t0_utc: datetime, seed: int, max_pdop: float = 6.0) -> dict[str, np.ndarray]:
    """Simulated fixes at every trajectory epoch, following the forecast at that place and time.

    Returns true-minus-reported errors ``de_m, dn_m, du_m``, ``status`` (NavSatStatus),
    ``sigma_h_m, sigma_v_m`` (the standard deviations the errors are drawn with), ``usable``
    and ``pdop`` from the forecast.
    """
    rng = np.random.default_rng(seed)
    n = len(traj["t_s"])
    dt = float(np.median(np.diff(traj["t_s"]))) if n > 1 else 0.1
    i_sample = np.clip(np.searchsorted(forecast.chainage_m, traj["chainage_m"]), 0, forecast.n_samples - 1)
    times = forecast.times_utc.astype("datetime64[s]").astype(np.int64)
    t_abs = t0_utc.timestamp() + traj["t_s"]
    i_epoch = np.clip(np.round(np.interp(t_abs, times, np.arange(len(times)))).astype(int), 0, len(times) - 1)
    usable = forecast.usable[i_sample, i_epoch].astype(int)
    blocked = forecast.blocked[i_sample, i_epoch].astype(int)
    pdop = forecast.pdop[i_sample, i_epoch].astype(float)

    status = np.full(n, -1, int)
    sig_h = np.full(n, np.nan)
    ok = (usable >= 4) & (pdop <= max_pdop)
    rtk = ok & (usable >= 10) & (pdop <= 2.5) & (blocked <= 1.5 * usable)
    flt = ok & ~rtk & (usable >= 6)
    status[ok] = 0
    status[flt] = 1
    status[rtk] = 2
    # short dropouts where the sky is tight, as a receiver loses lock on marginal signals
    drop = np.zeros(n, bool)
    k = 0
    while k < n:
        if ok[k] and usable[k] <= 5 and rng.random() < 0.04 * dt:
            drop[k:k + int(rng.uniform(0.5, 3.0) / dt)] = True
        k += 1
    status[drop] = -1
    # RTK needs ~10 s of continuous tracking to fix the ambiguities again after an outage
    since = 0.0
    for k in range(n):
        since = since + dt if status[k] >= 0 else 0.0
        if status[k] == 2 and since < 10.0:
            status[k] = 1
    sig_h[status == 2] = 0.012 * np.maximum(pdop[status == 2], 1.0)
    sig_h[status == 1] = 0.35 * pdop[status == 1]
    sig_h[status == 0] = 1.2 * pdop[status == 0]
    # multipath: reflections off facades when many satellites are blocked; jumps across the street
    mp_sigma = np.where((status >= 0) & (status <= 1) & (usable < 14), 0.15 * blocked, 0.0)
    yaw = traj["yaw_rad"]
    across = np.stack([np.cos(yaw), -np.sin(yaw)], 1)
    along = np.stack([np.sin(yaw), np.cos(yaw)], 1)
    bias = np.zeros(2)
    mp = np.zeros((n, 2))
    for k in range(n):
        if mp_sigma[k] > 0 and rng.random() < 0.15 * dt:
            bias = rng.normal(0, mp_sigma[k]) * across[k] * 1.4 + rng.normal(0, 0.5 * mp_sigma[k]) * along[k]
        bias *= math.exp(-dt / 4.0) if mp_sigma[k] > 0 else 0.0
        mp[k] = bias
    # time-correlated receiver noise (first-order Gauss-Markov, 2 s), unit variance
    phi = math.exp(-dt / 2.0)
    w = rng.normal(size=(n, 3))
    g = np.zeros((n, 3))
    for k in range(n):
        g[k] = (phi * g[k - 1] if k else 0.0) + math.sqrt(1 - phi * phi) * w[k]
    sigma_h = np.sqrt(np.nan_to_num(sig_h) ** 2 + mp_sigma ** 2)
    err = g[:, :2] * np.nan_to_num(sig_h)[:, None] + mp
    sigma_v = 1.8 * sigma_h
    du = g[:, 2] * 1.8 * np.nan_to_num(sig_h)
    sigma_h[status < 0] = np.nan
    sigma_v[status < 0] = np.nan
    return {"de_m": err[:, 0], "dn_m": err[:, 1], "du_m": du, "status": status, "sigma_h_m": sigma_h,
            "sigma_v_m": sigma_v, "usable": usable, "pdop": pdop}


# ----------------------------------------------------------------------------- scene


def parked_vehicles(scene: StreetScene, route_xy: np.ndarray, seed: int, spacing_m: float = 22.0) -> list[Vehicle]:
    """Cars parked along both kerbs of the route (none where the carriageway is too narrow)."""
    rng = np.random.default_rng(seed)
    path, s = smooth_path(route_xy, step_m=1.0, sigma_m=1.0)
    d = np.gradient(path, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    out = []
    pos = 15.0
    while pos < s[-1] - 15:
        i = int(np.searchsorted(s, pos))
        half = float(scene.road_half_width(np.array([pos]))[0])
        side = 1.0 if rng.random() < 0.5 else -1.0
        if half >= 4.6 and rng.random() < 0.7:
            n = np.array([d[i, 1], -d[i, 0]]) * side
            lat = half - 1.05
            xy = path[i] + n * lat
            yaw = math.degrees(math.atan2(d[i, 0], d[i, 1])) + (180.0 if rng.random() < 0.3 else 0.0)
            out.append(Vehicle(float(xy[0]), float(xy[1]), yaw, float(rng.uniform(3.9, 4.8)), float(rng.uniform(1.7, 1.9)),
                               float(rng.uniform(1.4, 1.7)), tuple(CAR_COLOURS[rng.integers(len(CAR_COLOURS))]), len(out)))
        pos += spacing_m * rng.uniform(0.4, 1.6)
    return out


def move_some(vehicles: list[Vehicle], seed: int, share: float = 0.25) -> list[Vehicle]:
    """The same street a few hours later: some cars gone, some moved along the kerb."""
    rng = np.random.default_rng(seed)
    out = []
    for v in vehicles:
        r = rng.random()
        if r < share / 2:
            continue  # drove away
        if r < share:
            yaw = math.radians(v.yaw_deg)
            dl = rng.uniform(-6, 6)
            v = Vehicle(v.x_m + math.sin(yaw) * dl, v.y_m + math.cos(yaw) * dl, v.yaw_deg, v.length_m, v.width_m,
                        v.height_m, tuple(CAR_COLOURS[rng.integers(len(CAR_COLOURS))]), v.id + 10000)
        out.append(v)
    return out


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z]) * (1 if w >= 0 else -1)


# ----------------------------------------------------------------------------- rendering

# One scene per drive in each render worker process (open3d scenes do not cross processes).
_WORKER_SCENES: dict[str, StreetScene] = {}


def project_scene(project_dir: str) -> tuple[StreetScene, np.ndarray]:
    """:func:`build_scene` of the project in ``project_dir`` (a picklable scene factory)."""
    from geoloc_studio.project import Project

    return build_scene(Project.load(project_dir))


def _worker_init(make_scene: Callable[[], tuple[StreetScene, np.ndarray]],
                 vehicles_by_drive: dict[str, list[Vehicle]]) -> None:
    scene, _ = make_scene()
    _WORKER_SCENES.update({name: scene.with_vehicles(v) for name, v in vehicles_by_drive.items()})


@contextmanager
def frame_renderer(make_scene: Callable[[], tuple[StreetScene, np.ndarray]],
                   vehicles_by_drive: dict[str, list[Vehicle]], workers: int = 2):
    """Yield ``render(tasks) -> iterator of JPEG bytes`` (in task order), over ``workers`` processes.

    ``make_scene`` (picklable, e.g. ``functools.partial(project_scene, dir)``) builds the scene
    in every worker; tasks are ``(drive, cam_from_world, lighting, noise_seed, jpeg_quality)``.
    Iterators made before any is consumed render concurrently.
    """
    if workers > 1:
        import multiprocessing

        # spawn, not fork: the parent may hold an open3d/Embree scene and its threads
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(workers, initializer=_worker_init, initargs=(make_scene, vehicles_by_drive)) as pool:
            yield lambda tasks: pool.imap(_render_task, tasks, chunksize=2)
    else:
        _worker_init(make_scene, vehicles_by_drive)
        try:
            yield lambda tasks: map(_render_task, tasks)
        finally:
            _WORKER_SCENES.clear()


def _encode_jpeg(rgb: np.ndarray, quality: int) -> bytes:
    import cv2

    _ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    return jpg.tobytes()


def _render_task(task: tuple) -> bytes:
    name, T, lighting, noise_seed, quality = task
    rgb = _WORKER_SCENES[name].render(T, pinhole_K(), WIDTH, HEIGHT, lighting=lighting, noise_seed=noise_seed)
    return _encode_jpeg(rgb, quality)


@dataclass
class DrivePlan:
    """Everything about one drive except its pixels: states, fixes, poses, which epochs get frames."""

    spec: DriveSpec
    traj: dict[str, np.ndarray]
    gnss: dict[str, np.ndarray]
    z_ground_m: np.ndarray
    cam_from_world: list[np.ndarray]
    exposure: np.ndarray
    has_image: np.ndarray

    def render_tasks(self, jpeg_quality: int) -> list[tuple]:
        return [(self.spec.name, self.cam_from_world[k],
                 self.spec.lighting.with_exposure(self.spec.lighting.exposure * self.exposure[k]),
                 self.spec.seed * 100000 + k, jpeg_quality) for k in np.flatnonzero(self.has_image)]


def plan_drive(spec: DriveSpec, scene: StreetScene, route_xy: np.ndarray, forecast,
               frame_windows: list[tuple[float, float]], frame_every: int = 1) -> DrivePlan:
    """``frame_every`` N: a frame at every N-th camera epoch only (GNSS and IMU keep their rates)."""
    traj = trajectory(route_xy, spec)
    n = len(traj["t_s"])
    gn = gnss_fixes(traj, forecast, spec.start_utc, spec.seed)
    z_ground = scene.ground_height(traj["x_m"], traj["y_m"])
    rng = np.random.default_rng(spec.seed + 7)
    pitch = 0.25 * np.sin(traj["t_s"] * 1.3 + rng.uniform(0, 6)) + rng.normal(0, 0.05, n)
    roll = 0.20 * np.sin(traj["t_s"] * 0.9 + rng.uniform(0, 6)) + rng.normal(0, 0.05, n)
    exposure = 1.0 + 0.06 * np.sin(2 * np.pi * traj["t_s"] / 23.0) + 0.04 * np.sin(2 * np.pi * traj["t_s"] / 7.3)
    has_image = np.zeros(n, bool)
    for lo, hi in frame_windows:
        has_image |= (traj["chainage_m"] >= lo) & (traj["chainage_m"] <= hi)
    has_image &= np.arange(n) % max(int(frame_every), 1) == 0
    poses = [cam_from_world((traj["x_m"][k], traj["y_m"][k], z_ground[k] + CAMERA_HEIGHT_M),
                            math.degrees(traj["yaw_rad"][k]), pitch[k], roll[k]) for k in range(n)]
    return DrivePlan(spec, traj, gn, z_ground, poses, exposure, has_image)


def write_drive(path: Path, plan: DrivePlan, jpegs, to_wgs84) -> dict:
    """Write one planned drive; ``jpegs`` yields the encoded frames in epoch order.

    Returns a summary dict (counts, sizes, fix-status histogram).
    """
    from geoloc_samples.odometry import wheel_odometry, write_odometry
    from geoloc_studio.drives.write import DriveWriter
    from geoloc_studio.fsutil import atomic_write_text

    spec, traj, gn, z_ground = plan.spec, plan.traj, plan.gnss, plan.z_ground_m
    odo = wheel_odometry(traj["t_s"], np.stack([traj["x_m"], traj["y_m"]], 1), spec.seed + 9)
    n = len(traj["t_s"])
    t0_ns = int(spec.start_utc.timestamp() * 1e9)
    rng = np.random.default_rng(spec.seed + 5)
    K = pinhole_K()
    gt_rows = []
    n_frames = 0
    jpeg_bytes = 0
    topics = {"image": "/camera/image/compressed", "camera_info": "/camera/camera_info", "gnss": "/gnss/fix"}
    tmp = path.with_name(path.name + ".tmp")
    with DriveWriter(tmp, spec.encoding, topics=topics) as w:
        for k in range(n):
            stamp = t0_ns + int(round(traj["t_s"][k] * 1e9))
            T = plan.cam_from_world[k]
            cam_pos = (traj["x_m"][k], traj["y_m"][k], z_ground[k] + CAMERA_HEIGHT_M)
            q = _quat_wxyz(T[:3, :3].T)
            # IMU at 50 Hz between camera epochs
            if spec.encoding == "ros2":
                for j in range(5):
                    tj = traj["t_s"][k] + j * 0.02
                    kk = min(k + 1, n - 1)
                    yaw_rate = (traj["yaw_rad"][kk] - traj["yaw_rad"][k]) / 0.1 if kk > k else 0.0
                    acc = (traj["speed_m_s"][kk] - traj["speed_m_s"][k]) / 0.1 if kk > k else 0.0
                    enu_yaw = math.pi / 2 - traj["yaw_rad"][k] - yaw_rate * j * 0.02
                    w.imu(t0_ns + int(round(tj * 1e9)), [0.0, 0.0, math.sin(enu_yaw / 2), math.cos(enu_yaw / 2)],
                          [rng.normal(0, 0.002), rng.normal(0, 0.002), -yaw_rate + rng.normal(0, 0.002)],
                          [acc + rng.normal(0, 0.05), traj["speed_m_s"][k] * -yaw_rate + rng.normal(0, 0.05),
                           9.81 + rng.normal(0, 0.05)])
                    if 5 * k + j < len(odo["t_s"]):  # wheel odometry at 50 Hz, beside the IMU
                        write_odometry(w, odo, 5 * k + j, t0_ns)
            # GNSS antenna above the camera's ground point
            st = int(gn["status"][k])
            lon, lat = to_wgs84(traj["x_m"][k] + gn["de_m"][k], traj["y_m"][k] + gn["dn_m"][k])
            if st < 0:
                lat = lon = alt = float("nan")
                cov = [0.0] * 9
            else:
                alt = z_ground[k] + ANTENNA_HEIGHT_M + gn["du_m"][k] + GEOID_ODN_TO_WGS84_M
                sh, sv = gn["sigma_h_m"][k] ** 2, gn["sigma_v_m"][k] ** 2
                cov = [sh, 0, 0, 0, sh, 0, 0, 0, sv]
            w.navsat_fix(stamp, lat, lon, alt, st, cov, log_ns=stamp + int(rng.integers(2_000_000, 9_000_000)))
            if plan.has_image[k]:
                jpg = next(jpegs)
                log = stamp + int(rng.integers(15_000_000, 40_000_000))  # encode + transport latency
                w.compressed_image(stamp, jpg, "jpeg", log_ns=log)
                w.camera_info(stamp, K, WIDTH, HEIGHT, log_ns=log)
                n_frames += 1
                jpeg_bytes += len(jpg)
            gt_rows.append((stamp / 1e9, *cam_pos, *q, int(plan.has_image[k])))
    tmp.replace(path)
    lines = ["# ground truth, camera centre in EPSG:27700 + ODN height; q = world_from_cam (OpenCV camera axes)",
             "t_s,x_m,y_m,z_m,qw,qx,qy,qz,image"]
    lines += [f"{r[0]:.3f},{r[1]:.3f},{r[2]:.3f},{r[3]:.3f},{r[4]:.6f},{r[5]:.6f},{r[6]:.6f},{r[7]:.6f},{r[8]}"
              for r in gt_rows]
    atomic_write_text(gt_path(path), "\n".join(lines) + "\n")
    hist = {int(s): int((gn["status"] == s).sum()) for s in (-1, 0, 1, 2)}
    ch = traj["chainage_m"][plan.has_image]
    return {"name": spec.name, "path": str(path), "epochs": n, "frames": n_frames, "bytes": path.stat().st_size,
            "odometry_scale_error": float(odo["scale_error"]) if spec.encoding == "ros2" else None,
            "jpeg_kib_mean": jpeg_bytes / max(n_frames, 1) / 1024, "duration_s": float(traj["t_s"][-1]),
            "status_histogram": hist, "chainage_m": (float(traj["chainage_m"][0]), float(traj["chainage_m"][-1])),
            "frame_chainage_m": (float(ch.min()), float(ch.max())) if len(ch) else None}


def gt_path(mcap_path: Path) -> Path:
    """``drives/NAME.gt.csv`` beside ``drives/NAME.mcap``."""
    return mcap_path.with_suffix("").with_suffix(".gt.csv")


def frame_windows(segments, margin_m: float) -> list[tuple[float, float]]:
    """Chainage windows of every visual segment +- ``margin_m``, overlapping ones merged."""
    out: list[list[float]] = []
    for lo, hi in sorted((s.start_m - margin_m, s.end_m + margin_m) for s in segments if s.mode == "visual"):
        if out and lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return [(lo, hi) for lo, hi in out]


def chosen_segments(segments, ids: Sequence[str], where) -> list:
    """The visual segments named ``ids`` (an InputError naming ``where`` for any other name)."""
    from geoloc_studio.errors import InputError

    known = [s.id for s in segments if s.mode == "visual"]
    unknown = [i for i in ids if i not in known]
    if unknown:
        raise InputError(f"{where}: no visual segment {', '.join(unknown)} (visual segments: {', '.join(known) or 'none'})")
    return [s for s in segments if s.id in ids]


def build_scene(project) -> tuple[StreetScene, np.ndarray]:
    import rasterio

    from geoloc_studio.route import read_route

    root = project.root
    buildings = load_buildings(root / "buildings.geojson")
    with rasterio.open(project.resolve(project.model.inputs.dtm)) as ds:
        dtm = (ds.read(1, masked=True).filled(np.nan), ds.transform)
    route = read_route(project.resolve(project.model.inputs.route.path), project.model.inputs.route.layer,
                       project.model.crs)
    scene = StreetScene.from_buildings(buildings, dtm, route.xy_m, seed=20220204)
    return scene, route.xy_m


def generate(project_dir: Path, quick: bool = False, frame_margin_m: float = 60.0,
             progress: Callable[[float, str], None] | None = None, only: Sequence[str] | None = None,
             workers: int = 2, jpeg_quality: int = 85, clip_start_m: float | None = None,
             segment_ids: Sequence[str] | None = None, qa_every: int | None = None) -> list[dict]:
    """Generate the sample drives (see the module docstring) and register them in the project.

    Frames of ``mapping`` and ``qa`` cover every visual segment +- ``frame_margin_m``
    (``segment_ids``: only those segments, and without ``only`` only ``mapping`` and ``qa``: a
    first map needs no Foxglove clip; ``quick``: the first tenth of each window); ``qa`` has a frame at
    every ``qa_every``-th camera epoch (default :func:`qa_frame_every`); ``clip_foxglove`` is 60 m from
    ``clip_start_m`` (default: 20 m before the first visual segment). Frames are rendered in
    ``workers`` processes (1: in this process); the output does not depend on ``workers``.
    """
    from pyproj import Transformer

    from geoloc_studio.errors import InputError
    from geoloc_studio.forecast.pipeline import run_forecast
    from geoloc_studio.project import Project

    project = Project.load(project_dir)
    say = progress or (lambda _f, _m: None)
    say(0.0, "forecast (cached after the first run)")
    forecast = run_forecast(project)
    segments = project.model.segments or forecast.segments
    if segment_ids:
        segments = chosen_segments(segments, segment_ids, project.file)
        only = only or ("mapping", "qa")
    windows = frame_windows(segments, frame_margin_m)
    if not windows:
        raise InputError(f"{project.file}: no visual segments, so no stretch needs camera frames")
    if quick:
        windows = [(lo, lo + (hi - lo) / 10) for lo, hi in windows]
    say(0.01, "scene: extruding buildings")
    scene, route_xy = build_scene(project)
    cars = parked_vehicles(scene, route_xy, seed=11)
    to_wgs84 = Transformer.from_crs(project.model.crs, "EPSG:4326", always_xy=True).transform
    lon0, lat0 = to_wgs84(*route_xy.mean(0))

    def light(t: datetime, strength: float, ambient: float, tint) -> Lighting:
        az, el = sun_azel_deg(t, lon0, lat0)
        return Lighting(az, max(el, 2.0), strength, ambient, 1.0, tint)

    t_map = datetime(2022, 2, 4, 9, 40, tzinfo=UTC)
    t_qa = datetime(2022, 2, 4, 14, 20, tzinfo=UTC)
    first = min(s.start_m for s in segments if s.mode == "visual")
    clip_lo = first - 20.0 if clip_start_m is None else clip_start_m
    clip_win = (clip_lo, clip_lo + 60.0)
    specs = [
        (DriveSpec("mapping", t_map, -1.6, light(t_map, 0.85, 0.42, (1.05, 0.99, 0.92)), 101), cars, windows),
        (DriveSpec("qa", t_qa, 0.6, light(t_qa, 0.55, 0.55, (1.02, 1.0, 0.97)), 202), move_some(cars, 12), windows),
        (DriveSpec("clip_foxglove", datetime(2022, 2, 4, 12, 5, tzinfo=UTC), -1.6,
                   Lighting.overcast(), 303, "protobuf", 8.0, clip_win), cars, [clip_win]),
    ]
    specs = [s for s in specs if not only or s[0].name in only]
    every = qa_frame_every(segment_ids, qa_every)
    plans = [plan_drive(spec, scene, route_xy, forecast, win, every if spec.name == "qa" else 1)
             for spec, _v, win in specs]
    tasks = [p.render_tasks(jpeg_quality) for p in plans]
    total = sum(len(t) for t in tasks)
    vehicles = {spec.name: v for spec, v, _w in specs}
    say(0.02, f"rendering {total} frames ({', '.join(f'{p.spec.name} {len(t)}' for p, t in zip(plans, tasks))}) "
              f"in {workers} process{'es' if workers > 1 else ''}")
    drives_dir = project.root / "drives"
    drives_dir.mkdir(exist_ok=True)
    t_start = time.perf_counter()
    done = 0

    def counted(it):
        nonlocal done
        for jpg in it:
            done += 1
            if done % 20 == 0 or done == total:
                el = time.perf_counter() - t_start
                eta = el / done * (total - done)
                say(0.02 + 0.98 * done / total, f"{done}/{total} frames, {el:.0f} s, {el / done:.2f} s/frame, "
                                                 f"~{eta / 60:.0f} min left")
            yield jpg

    summaries = []
    with frame_renderer(functools.partial(project_scene, str(project.root)), vehicles, workers) as render:
        streams = [render(t) for t in tasks]
        for plan, stream in zip(plans, streams):
            summaries.append(write_drive(drives_dir / f"{plan.spec.name}.mcap", plan, counted(stream), to_wgs84))
            register_drive(project.root, plan.spec.name)
    return summaries


def qa_frame_every(segment_ids: Sequence[str] | None, qa_every: int | None = None) -> int:
    """The QA drive's frame interval in camera epochs: ``qa_every`` when given, else 3 for a first
    map of chosen segments (3.3 Hz: ~44 relocalisation frames per 100 m of the sample's seg-002
    window, a third of the rendering and relocalising), else every epoch (10 Hz)."""
    if qa_every is not None:
        return qa_every
    return 3 if segment_ids else 1


def register_drive(project_dir: Path, name: str) -> None:
    """Record ``drives/NAME.mcap`` in the project file (re-read first: others may have edited it)."""
    from geoloc_studio.project import DriveInput, Project

    project = Project.load(project_dir)
    topics = {"image": "/camera/image/compressed", "camera_info": "/camera/camera_info", "gnss": "/gnss/fix"}
    entry = DriveInput(name=name, path=f"drives/{name}.mcap", topics=topics)
    drives = list(project.model.inputs.drives)
    if any(d == entry for d in drives):
        return
    project.model.inputs.drives = [d for d in drives if d.name != name] + [entry]
    project.save()


def format_summary(s: dict) -> str:
    frames = (f"{s['frames']} frames at {s['frame_chainage_m'][0]:.1f}-{s['frame_chainage_m'][1]:.1f} m "
              f"(JPEG {s['jpeg_kib_mean']:.0f} KiB mean)" if s["frames"] else "no frames")
    return (f"{s['name']}: {s['epochs']} GNSS epochs over {s['duration_s']:.0f} s, {frames}, "
            f"{s['bytes'] / 1e6:.1f} MB, status {s['status_histogram']}")


def main(argv: list[str] | None = None) -> int:
    from geoloc_studio.cli import argtypes

    ap = argparse.ArgumentParser(prog="python -m geoloc_samples.drives", description=__doc__.split("\n")[0])
    ap.add_argument("project", nargs="?", default="sample_projects/urban_canyon")
    ap.add_argument("--quick", action="store_true", help="render only the first tenth of each frame window")
    ap.add_argument("--frame-margin-m", type=float, default=60.0,
                    help="frames this far before/after every visual segment (default 60)")
    ap.add_argument("--only", nargs="*", choices=DRIVE_NAMES, help="drive names to (re)generate")
    ap.add_argument("--workers", type=argtypes.positive_int, default=2, help="render processes (default 2)")
    ap.add_argument("--jpeg-quality", type=int, default=85)
    ap.add_argument("--segment", nargs="+", metavar="ID", help="frames only around these visual segments")
    ap.add_argument("--qa-every", type=argtypes.positive_int, metavar="N",
                    help="qa frames at every N-th camera epoch (default 3 with --segment, else 1)")
    args = ap.parse_args(argv)

    def progress(f: float, msg: str) -> None:
        print(f"[{f * 100:5.1f}%] {msg}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    for s in generate(Path(args.project), args.quick, args.frame_margin_m, progress, args.only, args.workers,
                      args.jpeg_quality, segment_ids=args.segment, qa_every=args.qa_every):
        print(format_summary(s))
    print(f"generated in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    # Run through the package module, so that render workers (spawned) find the functions by name.
    from geoloc_samples.drives import main as _main  # noqa: PLW0406 -- see above

    sys.exit(_main())
