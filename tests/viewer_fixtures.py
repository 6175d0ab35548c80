"""Small generated projects for the viewer tests: an L-shaped street between box buildings (a real
GeoTIFF DSM and DTM), the sample's GNSS element sets, two segments, a map pack written by the real
``write_map_pack`` for the first one (points on the facades), and a saved relocalisation run with
its reference CSV. Any projected CRS: national-grid and UTM southern-hemisphere magnitudes alike."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import rasterio
from rasterio.transform import from_origin

from geoloc_studio.mapping.frames import Camera
from geoloc_studio.mapping.mappack import DescriptorCodec, MapContent, write_map_pack

SAMPLE_TLE = Path(__file__).resolve().parent.parent / "sample_projects" / "urban_canyon" / "tle"
ORIGINS = {"EPSG:27700": (530000.0, 180000.0), "EPSG:32756": (334000.0, 6251000.0),  # London; Sydney (UTM 56S)
           "EPSG:3006": (674000.0, 6580000.0), "EPSG:32723": (333000.0, 7395000.0)}  # Stockholm; São Paulo (UTM 23S)
GROUND_M = 12.0
CAMERA = Camera(640, 480, 500.0, 500.0, 320.0, 240.0)


def route_xy(crs: str) -> np.ndarray:
    """An L: 300 m east, then 200 m north, from the CRS's origin."""
    x0, y0 = ORIGINS[crs]
    return np.array([[x0, y0], [x0 + 300.0, y0], [x0 + 300.0, y0 + 200.0]])


def _buildings(crs: str) -> list[tuple[float, float, float, float, float]]:
    """(x_min, y_min, x_max, y_max, height_m) boxes lining both sides of the L, 8 m from its centreline."""
    x0, y0 = ORIGINS[crs]
    rng = np.random.default_rng(3)
    boxes = []
    for x in np.arange(x0 - 20, x0 + 290, 24.0):
        for side in (-1, 1):
            near = y0 + side * 8.0
            far = near + side * 15.0
            boxes.append((x, min(near, far), x + 20, max(near, far), float(rng.uniform(10, 35))))
    for y in np.arange(y0 + 20, y0 + 210, 24.0):
        for side in (-1, 1):
            near = x0 + 300 + side * 8.0
            far = near + side * 15.0
            boxes.append((min(near, far), y, max(near, far), y + 20, float(rng.uniform(10, 35))))
    return boxes


def write_dsm(path: Path, crs: str, with_buildings: bool = True, cell_m: float = 2.0) -> None:
    x0, y0 = ORIGINS[crs]
    left, top = x0 - 400.0, y0 + 600.0
    n = int(1200 / cell_m)
    tr = from_origin(left, top, cell_m, cell_m)
    z = np.full((n, n), GROUND_M, np.float32)
    if with_buildings:
        xs = left + (np.arange(n) + 0.5) * cell_m
        ys = top - (np.arange(n) + 0.5) * cell_m
        for bx0, by0, bx1, by1, h in _buildings(crs):
            cols = (xs >= bx0) & (xs < bx1)
            rows = (ys >= by0) & (ys < by1)
            z[np.ix_(rows, cols)] = GROUND_M + h
    with rasterio.open(path, "w", driver="GTiff", width=n, height=n, count=1, dtype="float32", crs=crs, transform=tr,
                       nodata=-9999.0) as ds:
        ds.write(z, 1)


def facade_points(crs: str, chainage_m: tuple[float, float], n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points on the facades along the first leg of the L within ``chainage_m``, and their colours."""
    x0, y0 = ORIGINS[crs]
    rng = np.random.default_rng(seed)
    x = x0 + rng.uniform(*chainage_m, n)
    side = rng.choice([-1.0, 1.0], n)
    y = y0 + side * (8.0 + rng.normal(0, 0.05, n))
    z = GROUND_M + rng.uniform(0.0, 10.0, n)
    rgb = np.column_stack([(x * 7) % 255, 90 + 80 * (side > 0), (z - GROUND_M) * 20]).astype(np.uint8)
    return np.column_stack([x, y, z]), rgb


def write_pack(dest: Path, crs: str, segment: dict, n_points: int = 20000, seed: int = 0, tile_size_m: float = 20.0) -> dict:
    """A real map pack (``write_map_pack``) of ``n_points`` facade points and keyframes every 2 m."""
    rng = np.random.default_rng(seed)
    pts, rgb = facade_points(crs, (segment["start_m"], segment["end_m"]), n_points, seed)
    codec = DescriptorCodec.fit(rng.integers(0, 255, (2000, 128)).astype(np.uint8), 8)
    x0, y0 = ORIGINS[crs]
    chain = np.arange(segment["start_m"], segment["end_m"], 2.0)
    centres = np.column_stack([x0 + chain, np.full(len(chain), y0 - 1.8), np.full(len(chain), GROUND_M + 1.6)])
    # world_from_cam of a level camera looking along +x: right = -y, down = -z, forward = +x
    rot = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    from scipy.spatial.transform import Rotation

    quat = np.tile(Rotation.from_matrix(rot).as_quat(), (len(chain), 1))
    content = MapContent(
        segment=segment, crs=crs, points_m=pts, colors=rgb, observations=rng.integers(3, 40, n_points),
        descriptors=rng.integers(0, 255, (n_points, codec.dims)).astype(np.uint8), codec=codec,
        keyframe_names=[f"kf{i:04d}.jpg" for i in range(len(chain))],
        keyframe_stamps_s=1000.0 + chain / 5.0, keyframe_chainage_m=chain, keyframe_centres_m=centres,
        keyframe_quat_xyzw=quat, camera=CAMERA, source_drive={"name": "mapping", "path": "drives/mapping.mcap",
                                                              "sha256": "0" * 64},
        tile_size_m=tile_size_m)
    return write_map_pack(content, dest)


def write_qa_run(root: Path, crs: str, segment: dict, fail_every: int = 5) -> dict:
    """A saved relocalisation run against the pack of ``segment`` with a reference CSV: every
    ``fail_every``-th frame failed, the others off by a few centimetres."""
    import hashlib

    x0, y0 = ORIGINS[crs]
    chain = np.arange(segment["start_m"] + 1, segment["end_m"] - 1, 2.5)
    stamps = 2000.0 + chain / 5.0
    truth = np.column_stack([x0 + chain, np.full(len(chain), y0 - 0.6), np.full(len(chain), GROUND_M + 1.6)])
    (root / "drives").mkdir(exist_ok=True)
    rows = ["t_s,x_m,y_m,z_m"] + [f"{t:.6f},{x:.4f},{y:.4f},{z:.4f}" for t, (x, y, z) in zip(stamps, truth)]
    (root / "drives" / "qa.gt.csv").write_text("\n".join(rows) + "\n")
    frames = []
    for i, (t, p) in enumerate(zip(stamps, truth)):
        if i % fail_every == fail_every - 1:
            frames.append({"stamp_s": t, "success": False, "matches": 10, "inliers": 0, "x_m": None, "y_m": None,
                           "z_m": None, "error_m": None, "error_h_m": None, "ms": 300.0})
        else:
            off = np.array([0.03 * (i % 3), 0.02, -0.01 * (i % 2)])
            frames.append({"stamp_s": t, "success": True, "matches": 300, "inliers": 120, "x_m": p[0] + off[0],
                           "y_m": p[1] + off[1], "z_m": p[2] + off[2], "error_m": float(np.linalg.norm(off)),
                           "error_h_m": float(np.hypot(off[0], off[1])), "ms": 300.0})
    ok = [f for f in frames if f["success"]]
    manifest = root / "maps" / segment["id"] / "manifest.json"
    run = {"segment": segment["id"], "drive": "qa", "map_pack": f"maps/{segment['id']}",
           "map_pack_manifest_sha256": hashlib.sha256(manifest.read_bytes()).hexdigest(),
           "reference": "drives/qa.gt.csv", "created_utc": "2026-12-16T12:00:00Z", "every": 1,
           "window_m": [segment["start_m"], segment["end_m"]],
           "summary": {"frames": len(frames), "succeeded": len(ok), "success_rate": len(ok) / len(frames),
                       "median_error_m": float(np.median([f["error_m"] for f in ok])), "p95_error_m": None,
                       "median_error_h_m": None, "mean_ms": 300.0, "with_reference": len(frames)},
           "frames": frames}
    path = root / "qa" / "relocalise" / f"{segment['id']}--qa.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(run, indent=1))
    return run


SEGMENTS = [{"id": "seg-a", "start_m": 60.0, "end_m": 160.0, "margin_m": 10.0},
            {"id": "seg-b", "start_m": 360.0, "end_m": 440.0, "margin_m": 10.0}]


def write_project(root: Path, crs: str = "EPSG:27700", with_pack: bool = True, with_qa: bool = True,
                  n_points: int = 20000, with_dtm: bool = True) -> Path:
    """The whole project; seg-b never gets a pack (the "needs work" state)."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    epsg = crs.split(":")[1]
    (root / "route.geojson").write_text(json.dumps({
        "type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": f"urn:ogc:def:crs:EPSG::{epsg}"}},
        "features": [{"type": "Feature", "properties": {},
                      "geometry": {"type": "LineString", "coordinates": route_xy(crs).tolist()}}]}))
    write_dsm(root / "dsm.tif", crs)
    if with_dtm:
        write_dsm(root / "dtm.tif", crs, with_buildings=False)
    shutil.copytree(SAMPLE_TLE, root / "tle", dirs_exist_ok=True)
    tles = sorted(p.name for p in (root / "tle").glob("*.txt"))
    segs = "\n".join(f'[[segments]]\nid = "{s["id"]}"\nstart_m = {s["start_m"]}\nend_m = {s["end_m"]}\nmode = "visual"\n'
                     for s in SEGMENTS)
    (root / "project.toml").write_text(f'''schema_version = 1
name = "viewer-street"
crs = "{crs}"

[inputs]
dsm = ["dsm.tif"]
{'dtm = "dtm.tif"' if with_dtm else ''}
elements = [{", ".join(f'"tle/{t}"' for t in tles)}]

[inputs.route]
path = "route.geojson"

[forecast]
max_distance_m = 300.0
end_utc = 2022-02-04T09:00:00Z
step_s = 900

{segs}''')
    if with_pack:
        write_pack(root / "maps" / "seg-a", crs, SEGMENTS[0], n_points)
        if with_qa:
            write_qa_run(root, crs, SEGMENTS[0])
    return root
