"""A tiny real street for the mapping tests: textured building blocks either side of a straight
road, ray-cast with open3d, a forward-looking level camera, and GNSS fixes good in the margins
and bad in between (fixed seeds)."""

from __future__ import annotations

import math

import numpy as np

from geoloc_studio.mapping.frames import Camera, Frame, GnssFix

ORIGIN_M = np.array([530000.0, 180000.0, 10.0])  # British National Grid, street start
CAMERA = Camera(480, 360, 400.0, 400.0, 240.0, 180.0)
CAMERA_HEIGHT_M = 1.6


def _hash(ix, iy, iz, salt):
    h = (ix * 73856093) ^ (iy * 19349663) ^ (iz * 83492791) ^ (salt * 2654435761)
    h = (h ^ (h >> 13)) * 1274126177
    return ((h ^ (h >> 16)) & 0xFFFF) / 65535.0


def _texture(p: np.ndarray, normal: np.ndarray, block: np.ndarray) -> np.ndarray:
    """Blocky multi-scale random colours keyed on the surface point: unique, SIFT-friendly."""
    out = np.zeros((len(p), 3))
    for scale, weight in ((0.5, 0.4), (1.5, 0.4), (4.0, 0.2)):
        q = np.floor(p / scale).astype(np.int64)
        for c in range(3):
            out[:, c] += weight * _hash(q[:, 0], q[:, 1], q[:, 2], block * 7 + c + int(scale * 10))
    shade = 0.55 + 0.45 * np.abs(normal @ np.array([0.3, 0.5, 0.8]))
    return np.clip(out * shade[:, None] * 255, 0, 255)


class Street:
    """Building blocks along both sides of a street on the local x axis (y = 0 centre)."""

    def __init__(self, length_m: float = 70.0, half_width_m: float = 7.0, seed: int = 0):
        import open3d as o3d

        rng = np.random.default_rng(seed)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.block_of_geometry: list[int] = []
        block = 0
        for side in (-1, 1):
            x = -25.0
            while x < length_m + 25:
                w = rng.uniform(6, 14)
                depth = rng.uniform(8, 12)
                h = rng.uniform(7, 18)
                y0 = side * (half_width_m + rng.uniform(0, 1.5))
                box = o3d.geometry.TriangleMesh.create_box(w - 0.6, depth, h)
                box.translate([x, y0 if side > 0 else y0 - depth, 0.0])
                self._add(box, block)
                block += 1
                x += w
        ground = o3d.geometry.TriangleMesh.create_box(length_m + 80, 60, 0.1)
        ground.translate([-40, -30, -0.1])
        self._add(ground, block)

    def _add(self, mesh, block: int) -> None:
        import open3d as o3d

        gid = self.scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
        assert gid == len(self.block_of_geometry)
        self.block_of_geometry.append(block)

    def render(self, centre_local_m: np.ndarray, world_from_cam: np.ndarray, camera: Camera = CAMERA) -> np.ndarray:
        """RGB uint8 image of the street from a camera at ``centre_local_m``."""
        import open3d as o3d

        u, v = np.meshgrid(np.arange(camera.width_px) + 0.5, np.arange(camera.height_px) + 0.5)
        d_cam = np.stack([(u - camera.cx_px) / camera.fx_px, (v - camera.cy_px) / camera.fy_px, np.ones_like(u)], -1)
        d = d_cam.reshape(-1, 3) @ world_from_cam.T
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        rays = np.hstack([np.broadcast_to(centre_local_m, d.shape), d]).astype(np.float32)
        ans = self.scene.cast_rays(o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy()
        hit = np.isfinite(t)
        gid = ans["geometry_ids"].numpy().astype(np.int64)
        normals = ans["primitive_normals"].numpy()
        img = np.tile(np.array([170.0, 200.0, 235.0]), (len(t), 1))  # sky
        p = centre_local_m + d[hit] * t[hit, None]
        blocks = np.array(self.block_of_geometry)[np.minimum(gid[hit], len(self.block_of_geometry) - 1)]
        img[hit] = _texture(p, normals[hit], blocks)
        return img.reshape(camera.height_px, camera.width_px, 3).astype(np.uint8)


def level_rotation(heading_rad: float, pitch_down_rad: float = 0.05) -> np.ndarray:
    """world_from_cam of a level camera looking along ``heading_rad`` (from local +x, CCW)."""
    fwd = np.array([math.cos(heading_rad) * math.cos(pitch_down_rad), math.sin(heading_rad) * math.cos(pitch_down_rad),
                    -math.sin(pitch_down_rad)])
    right = np.array([math.sin(heading_rad), -math.cos(heading_rad), 0.0])
    down = np.cross(fwd, right)
    return np.stack([right, down, fwd], axis=1)


def make_drive(street: Street, start_m: float, end_m: float, step_m: float, lateral_m: float = -1.8,
               good_until_m: float = 10.0, good_from_m: float | None = None, rate_hz: float = 10.0,
               speed_mps: float = 5.0, seed: int = 0, camera: Camera = CAMERA):
    """Frames every ``step_m`` along the street, their true poses, and GNSS fixes at every frame:
    RTK-good before ``good_until_m`` and after ``good_from_m``, degraded (large sigma, biased)
    in between. Returns (frames, fixes, truth) with truth rows (stamp_s, x, y, z) in BNG."""
    rng = np.random.default_rng(seed)
    s = np.arange(start_m, end_m + 1e-9, step_m)
    frames, fixes, truth = [], [], []
    good_from_m = end_m - 10.0 if good_from_m is None else good_from_m
    for x in s:
        stamp = 1000.0 + x / speed_mps
        y = lateral_m + 0.15 * math.sin(x / 9.0)
        centre = np.array([x, y, CAMERA_HEIGHT_M])
        heading = math.atan2(0.15 / 9.0 * math.cos(x / 9.0), 1.0)
        frames.append(Frame(stamp_s=stamp, data=street.render(centre, level_rotation(heading), camera)))
        world = ORIGIN_M + centre
        truth.append([stamp, *world])
        good = x <= good_until_m or x >= good_from_m
        if good:
            fix = world + rng.normal(scale=[0.02, 0.02, 0.04])
            fixes.append(GnssFix(stamp, *fix, status=2, sigma_h_m=0.02, sigma_v_m=0.04))
        else:
            fix = world + np.array([2.5, -3.0, 4.0]) + rng.normal(scale=1.5, size=3)
            fixes.append(GnssFix(stamp, *fix, status=0, sigma_h_m=4.0, sigma_v_m=8.0))
    route_xy = ORIGIN_M[:2] + np.array([[-30.0, 0.0], [200.0, 0.0]])
    route_chain = np.array([0.0, 230.0])  # chainage = local x + 30
    return frames, fixes, np.array(truth), route_xy, route_chain


def write_project(root, street: Street, segment=(40.0, 60.0), margin_m: float = 10.0) -> None:
    """A minimal project around the street: route, one visual segment, a mapping drive and a
    QA drive (another lane, with its ground-truth CSV) as ROS 2 MCAP files."""
    from pathlib import Path

    from geoloc_samples.street_project import write_street_drive, write_street_project

    root = Path(root)
    (root / "drives").mkdir(parents=True, exist_ok=True)
    write_street_project(root, name="street", crs="EPSG:27700", route_xy_m=ORIGIN_M[:2] + np.array([[-30.0, 0], [200.0, 0]]),
                         segment={"id": "seg-t", "start_m": segment[0], "end_m": segment[1]}, elements=["tle.txt"],
                         forecast={"margin_m": margin_m})
    drives = {"mapping": make_drive(street, 0, 42, 0.5, good_until_m=8, good_from_m=34),
              "qa": make_drive(street, 1.3, 40, 2.5, lateral_m=-0.6, seed=5)}
    for name, (frames, fixes, truth, _, _) in drives.items():
        write_street_drive(root / "drives" / f"{name}.mcap", frames, fixes, CAMERA, "EPSG:27700",
                           truth=truth if name == "qa" else None)


class Canyon(Street):
    """A long uniform street canyon: continuous facades on both sides (no side streets, no gaps,
    one building line), roofs 14-22 m, open squares of ``open_m`` at both ends. Local x runs
    along the street; :meth:`to_world` places it at ``bearing_deg`` (clockwise from grid north)."""

    def __init__(self, length_m: float = 160.0, half_width_m: float = 8.0, open_m: float = 30.0,
                 bearing_deg: float = 62.0, seed: int = 3):
        import open3d as o3d

        rng = np.random.default_rng(seed)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.block_of_geometry = []
        self.boxes: list[tuple[float, float, float, float, float]] = []  # x0, y0, width, depth, height (local)
        self.length_m, self.open_m, self.bearing_deg = length_m, open_m, bearing_deg
        block = 0
        for side in (-1, 1):
            x = open_m
            while x < length_m - open_m:
                w = min(rng.uniform(8, 16), length_m - open_m - x)
                depth, h = 12.0, rng.uniform(14, 22)
                y0 = half_width_m if side > 0 else -half_width_m - depth
                box = o3d.geometry.TriangleMesh.create_box(w, depth, h)
                box.translate([x, y0, 0.0])
                self._add(box, block)
                self.boxes.append((x, y0, w, depth, h))
                block += 1
                x += w
        # what a camera sees across the open squares at the ends: low buildings set back 25 m
        for x0 in (-40.0, length_m + 8.0):
            for y0 in (-45.0, 25.0):
                box = o3d.geometry.TriangleMesh.create_box(32.0, 20.0, 9.0)
                box.translate([x0, y0, 0.0])
                self._add(box, block)
                self.boxes.append((x0, y0, 32.0, 20.0, 9.0))
                block += 1
        ground = o3d.geometry.TriangleMesh.create_box(length_m + 120, 140, 0.1)
        ground.translate([-60, -70, -0.1])
        self._add(ground, block)

    @property
    def rotation(self) -> np.ndarray:
        """world_from_local (2x2): local +x along the bearing."""
        b = math.radians(self.bearing_deg)
        ex = np.array([math.sin(b), math.cos(b)])  # bearing clockwise from north
        ey = np.array([-ex[1], ex[0]])  # left of travel
        return np.stack([ex, ey], 1)

    def to_world(self, local_m: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(np.asarray(local_m, float))
        out = p.copy()
        out[:, :2] = p[:, :2] @ self.rotation.T
        return out + ORIGIN_M

    def rasters(self, cell_m: float = 0.5, pad_m: float = 80.0):
        """DSM and DTM (ground at ORIGIN z) on a north-up grid around the canyon: (dsm, dtm, transform)."""
        from rasterio.transform import from_origin

        corners = self.to_world(np.array([[-pad_m, -pad_m, 0], [self.length_m + pad_m, -pad_m, 0],
                                          [-pad_m, pad_m, 0], [self.length_m + pad_m, pad_m, 0]]))
        x0, y1 = np.floor(corners[:, 0].min()), np.ceil(corners[:, 1].max())
        nx = int(np.ceil((corners[:, 0].max() - x0) / cell_m))
        ny = int(np.ceil((y1 - corners[:, 1].min()) / cell_m))
        xs = x0 + (np.arange(nx) + 0.5) * cell_m
        ys = y1 - (np.arange(ny) + 0.5) * cell_m
        gx, gy = np.meshgrid(xs, ys)
        local = np.stack([gx.ravel() - ORIGIN_M[0], gy.ravel() - ORIGIN_M[1]], 1) @ self.rotation  # inverse rotation
        dsm = np.full(len(local), ORIGIN_M[2], np.float32)
        for bx, by, w, d, h in self.boxes:
            inside = (local[:, 0] >= bx) & (local[:, 0] < bx + w) & (local[:, 1] >= by) & (local[:, 1] < by + d)
            dsm[inside] = np.maximum(dsm[inside], ORIGIN_M[2] + h)
        dtm = np.full((ny, nx), ORIGIN_M[2], np.float32)
        return dsm.reshape(ny, nx), dtm, from_origin(x0, y1, cell_m, cell_m)


def canyon_drive(canyon: Canyon, step_m: float, lateral_m: float, speed_mps: float = 8.0, seed: int = 0,
                 camera: Camera = CAMERA, t0_s: float = 1000.0, fix_offset_s: float = 0.037,
                 rtk_margin_m: float = 6.0):
    """Frames every ``step_m`` through the canyon (open end to open end) and 10 Hz GNSS whose
    epochs fall ``fix_offset_s`` before each frame's: RTK (2 cm) in the open squares up to
    ``rtk_margin_m`` inside the facades, float (status 0, 4 m sigma, a multipath bias that
    wanders by metres) between. Returns (frames, fixes, truth rows (stamp, x, y, z))."""
    rng = np.random.default_rng(seed)
    xs = np.arange(2.0, canyon.length_m - 2.0 + 1e-9, step_m)
    frames, truth = [], []
    rot_local = level_rotation(0.0)
    for x in xs:
        stamp = t0_s + x / speed_mps
        centre = np.array([x, lateral_m + 0.1 * math.sin(x / 13.0), CAMERA_HEIGHT_M])
        frames.append(Frame(stamp_s=stamp, data=canyon.render(centre, rot_local, camera)))
        truth.append([stamp, *canyon.to_world(centre)[0]])
    truth = np.array(truth)
    fixes = []
    t_fix = np.arange(truth[0, 0] - fix_offset_s - 0.5, truth[-1, 0] + 0.5, 0.1)
    bias = np.zeros(3)
    for t in t_fix:
        x_local = (t - t0_s) * speed_mps
        p = canyon.to_world(np.array([x_local, lateral_m + 0.1 * math.sin(x_local / 13.0), CAMERA_HEIGHT_M]))[0]
        rtk = x_local < canyon.open_m + rtk_margin_m or x_local > canyon.length_m - canyon.open_m - rtk_margin_m
        if rtk:
            bias[:] = 0.0
            q = p + rng.normal(scale=[0.02, 0.02, 0.04])
            fixes.append(GnssFix(float(t), *map(float, q), status=2, sigma_h_m=0.02, sigma_v_m=0.04))
        else:
            bias = 0.98 * bias + rng.normal(scale=[0.5, 0.5, 0.8])
            q = p + bias + rng.normal(scale=1.0, size=3)
            fixes.append(GnssFix(float(t), *map(float, q), status=0, sigma_h_m=4.0, sigma_v_m=6.0))
    return frames, fixes, truth


# wheel odometry of the canyon drives (geoloc_samples.odometry.wheel_odometry of their ground truth)
CANYON_ODOMETRY_SEEDS = {"mapping": 41, "qa": 47}


def write_canyon_project(root, canyon: Canyon, step_m: float = 0.8, qa_step_m: float = 2.0,
                         odometry: bool = True) -> dict:
    """A project around ``canyon``: route along the street centre, DSM + DTM rasters, the visual
    segment over the facades, a mapping drive (lane at -1.6 m) and a QA drive (the other lane,
    +1.6 m, other seed) as ROS 2 MCAP, with ground truth for both and (``odometry``) 50 Hz wheel
    odometry with a tyre-radius scale error (``/odom``). Returns the truths."""
    import json
    import shutil
    from pathlib import Path

    import cv2
    import rasterio
    from pyproj import Transformer

    from geoloc_samples.odometry import wheel_odometry, write_odometry
    from geoloc_studio.drives.write import DriveWriter

    root = Path(root)
    (root / "drives").mkdir(parents=True, exist_ok=True)
    (root / "tle").mkdir(exist_ok=True)
    sample = Path(__file__).resolve().parents[1] / "sample_projects" / "urban_canyon" / "tle"
    for f in sorted(sample.glob("*.txt")):
        shutil.copy(f, root / "tle" / f.name)
    dsm, dtm, transform = canyon.rasters()
    for name, data in (("dsm.tif", dsm), ("dtm.tif", dtm)):
        with rasterio.open(root / name, "w", driver="GTiff", width=data.shape[1], height=data.shape[0], count=1,
                           dtype="float32", crs="EPSG:27700", transform=transform, nodata=-9999.0) as ds:
            ds.write(data, 1)
    ends = canyon.to_world(np.array([[-50.0, 0, 0], [canyon.length_m + 50.0, 0, 0]]))[:, :2]
    (root / "route.geojson").write_text(json.dumps({
        "type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::27700"}},
        "features": [{"type": "Feature", "properties": {},
                      "geometry": {"type": "LineString", "coordinates": ends.tolist()}}]}))
    seg = (50.0 + canyon.open_m, 50.0 + canyon.length_m - canyon.open_m)  # route chainage = local x + 50
    tle = ", ".join(f'"tle/{f.name}"' for f in sorted((root / "tle").glob("*.txt")))
    (root / "project.toml").write_text(f'''schema_version = 1
name = "canyon"
crs = "EPSG:27700"

[inputs]
dsm = ["dsm.tif"]
dtm = "dtm.tif"
elements = [{tle}]

[inputs.route]
path = "route.geojson"

[[inputs.drives]]
name = "mapping"
path = "drives/mapping.mcap"

[[inputs.drives]]
name = "qa"
path = "drives/qa.mcap"

[forecast]
margin_m = 10.0

[mapping]
antenna_above_camera_m = 0.0

[[segments]]
id = "seg-c"
start_m = {seg[0]}
end_m = {seg[1]}
mode = "visual"
''')
    to_wgs = Transformer.from_crs("EPSG:27700", "EPSG:4326", always_xy=True)
    k = np.array([[CAMERA.fx_px, 0, CAMERA.cx_px], [0, CAMERA.fy_px, CAMERA.cy_px], [0, 0, 1]])
    truths = {}
    for name, step, lateral, seed, t0 in (("mapping", step_m, -1.6, 0, 1000.0), ("qa", qa_step_m, 1.6, 7, 2800.0)):
        frames, fixes, truth = canyon_drive(canyon, step, lateral, seed=seed, t0_s=t0)
        truths[name] = truth
        with DriveWriter(root / "drives" / f"{name}.mcap") as w:
            w.camera_info(int((frames[0].stamp_s - 1.0) * 1e9), k, CAMERA.width_px, CAMERA.height_px, D=(0, 0, 0, 0, 0))
            events = [(f.stamp_s, 0, f) for f in frames] + [(g.stamp_s, 1, g) for g in fixes]
            if odometry:
                odo = wheel_odometry(truth[:, 0], truth[:, 1:3], CANYON_ODOMETRY_SEEDS[name])
                events += [(t, 2, j) for j, t in enumerate(odo["t_s"])]
            for _, kind, item in sorted(events, key=lambda e: (e[0], e[1])):
                if kind == 2:
                    write_odometry(w, odo, item)
                    continue
                t_ns = int(round(item.stamp_s * 1e9))
                if kind == 0:
                    _, buf = cv2.imencode(".jpg", item.data[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 92])
                    w.compressed_image(t_ns, buf.tobytes())
                else:
                    lon, lat = to_wgs.transform(item.x_m, item.y_m)
                    var_h, var_v = item.sigma_h_m ** 2, item.sigma_v_m ** 2
                    w.navsat_fix(t_ns, lat, lon, item.z_m, item.status, [var_h, 0, 0, 0, var_h, 0, 0, 0, var_v])
        rows = ["t_s,x_m,y_m,z_m"] + [f"{t:.6f},{x:.4f},{y:.4f},{z:.4f}" for t, x, y, z in truth]
        (root / "drives" / f"{name}.gt.csv").write_text("\n".join(rows) + "\n")
    return truths
