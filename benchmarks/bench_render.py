"""The sample-drive renderer against a baseline revision of it, on the sample's seg-002 drive.

    nice -n 10 .venv/bin/python benchmarks/bench_render.py [--baseline main] [--frames 16] [--every 25]

Builds the urban-canyon scene (with its parked cars) once with the current
``geoloc_samples.render`` and once with the file as it is at ``--baseline`` (read with ``git
show``), renders the same mapping-drive poses through seg-002 with both, interleaved frame by
frame so that the shared machine's load falls on both alike, and prints the time ratio, the
mean absolute pixel difference, OpenCV SIFT keypoint counts and the ratio-test SIFT matches
between consecutive frames (what SfM and relocalisation live on) for each.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RENDER_PY = "plugins/geoloc-samples/geoloc_samples/render.py"


def baseline_module(rev: str):
    src = subprocess.run(["git", "show", f"{rev}:{RENDER_PY}"], cwd=ROOT, check=True, capture_output=True,
                         text=True).stdout
    path = Path(tempfile.mkdtemp()) / "render_baseline.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("render_baseline", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["render_baseline"] = mod  # dataclasses look their module up by name
    spec.loader.exec_module(mod)
    return mod


def matches(a: np.ndarray, b: np.ndarray) -> int:
    """SIFT matches passing Lowe's ratio test (0.8) between two RGB frames."""
    import cv2

    sift = cv2.SIFT_create()
    _, da = sift.detectAndCompute(cv2.cvtColor(a, cv2.COLOR_RGB2GRAY), None)
    _, db = sift.detectAndCompute(cv2.cvtColor(b, cv2.COLOR_RGB2GRAY), None)
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2)
    return sum(1 for p in pairs if len(p) == 2 and p[0].distance < 0.8 * p[1].distance)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", default="main", help="git revision of render.py to compare with (default main)")
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--every", type=int, default=25, help="every N-th camera epoch of the drive (default 25)")
    ap.add_argument("--save", type=Path, help="write both renderings of the first frames here as PNG")
    args = ap.parse_args(argv)

    import open3d  # noqa: F401 -- imported before the timed scene builds, not inside the first
    import rasterio

    from geoloc_samples import render as new
    from geoloc_samples.city import load_buildings
    from geoloc_samples.drives import DriveSpec, parked_vehicles, sun_azel_deg, trajectory
    from geoloc_studio.project import Project
    from geoloc_studio.route import read_route

    old = baseline_module(args.baseline)
    project = Project.load(ROOT / "sample_projects/urban_canyon")
    buildings = load_buildings(project.root / "buildings.geojson")
    with rasterio.open(project.resolve(project.model.inputs.dtm)) as ds:
        dtm = (ds.read(1, masked=True).filled(np.nan), ds.transform)
    m = project.model
    route = read_route(project.resolve(m.inputs.route.path), m.inputs.route.layer, m.crs).xy_m
    t0 = time.perf_counter()
    scene_new = new.StreetScene.from_buildings(buildings, dtm, route, seed=20220204)
    build_new_s = time.perf_counter() - t0
    cars = parked_vehicles(scene_new, route, seed=11)
    scene_new = scene_new.with_vehicles(cars)
    t0 = time.perf_counter()
    scene_old = old.StreetScene.from_buildings(buildings, dtm, route, seed=20220204)
    build_old_s = time.perf_counter() - t0
    scene_old = scene_old.with_vehicles([old.Vehicle(**{k: getattr(c, k) for k in c.__dataclass_fields__})
                                         for c in cars])

    t_map = datetime(2022, 2, 4, 9, 40, tzinfo=UTC)
    az, el = sun_azel_deg(t_map, -0.1, 51.5)
    light = {"sun_azimuth_deg": az, "sun_elevation_deg": max(el, 2.0), "sun_strength": 0.85, "ambient": 0.42,
             "exposure": 1.0, "tint": (1.05, 0.99, 0.92)}
    traj = trajectory(route, DriveSpec("mapping", t_map, -1.6, new.Lighting(**light), 101))
    z = scene_new.ground_height(traj["x_m"], traj["y_m"])
    seg = next(s for s in m.segments if s.id == "seg-002") if m.segments else None
    lo, hi = (seg.start_m, seg.end_m) if seg else (1577.5, 1797.5)
    ks = np.flatnonzero((traj["chainage_m"] >= lo) & (traj["chainage_m"] <= hi))[::args.every][:args.frames]
    K = new.pinhole_K()
    # warm both (Embree builds its BVH on the first cast)
    T0 = new.cam_from_world((traj["x_m"][ks[0]], traj["y_m"][ks[0]], z[ks[0]] + 1.6), 0.0)
    scene_old.render(T0, K, lighting=old.Lighting(**light))
    scene_new.render(T0, K, lighting=new.Lighting(**light))

    times = {"old": 0.0, "new": 0.0}
    imgs: dict[str, list[np.ndarray]] = {"old": [], "new": []}
    for i, k in enumerate(ks):
        T = new.cam_from_world((traj["x_m"][k], traj["y_m"][k], z[k] + 1.6), math.degrees(traj["yaw_rad"][k]),
                               0.2 * math.sin(k), 0.15 * math.cos(k))
        order = [("old", scene_old, old), ("new", scene_new, new)]
        for name, scene, mod in (order if i % 2 == 0 else order[::-1]):
            t0 = time.perf_counter()
            img = scene.render(T, K, 640, 480, lighting=mod.Lighting(**light), noise_seed=int(k))
            times[name] += time.perf_counter() - t0
            imgs[name].append(img)
    n = len(ks)
    diff = [np.abs(a.astype(float) - b.astype(float)).mean() for a, b in zip(imgs["old"], imgs["new"])]
    same = [float((np.abs(a.astype(int) - b.astype(int)).max(axis=2) <= 8).mean()) for a, b in
            zip(imgs["old"], imgs["new"])]
    sift = {name: [new.sift_count(im) for im in imgs[name]] for name in imgs}
    pairs = {name: [matches(a, b) for a, b in zip(imgs[name][:-1], imgs[name][1:])] for name in imgs}
    print(f"load {os.getloadavg()[0]:.1f}; {n} frames of seg-002 (every {args.every}th mapping epoch), 640x480; "
          f"baseline render.py at {args.baseline}")
    print(f"scene build: baseline {build_old_s:.1f} s, new {build_new_s:.1f} s")
    print(f"frame time: baseline {times['old'] / n * 1000:.0f} ms, new {times['new'] / n * 1000:.0f} ms, "
          f"ratio {times['old'] / times['new']:.2f}x")
    print(f"mean abs difference per frame (0-255): median {np.median(diff):.2f}, max {max(diff):.2f}; "
          f"pixels within 8 levels: {np.median(same):.1%} (median)")
    print(f"SIFT keypoints per frame: baseline {np.median(sift['old']):.0f}, new {np.median(sift['new']):.0f} (median)")
    print(f"SIFT ratio-test matches, consecutive sampled frames: baseline {np.median(pairs['old']):.0f}, "
          f"new {np.median(pairs['new']):.0f} (median)")
    if args.save:
        import cv2

        args.save.mkdir(parents=True, exist_ok=True)
        for i in range(min(3, n)):
            for name in imgs:
                cv2.imwrite(str(args.save / f"frame{i}_{name}.png"), cv2.cvtColor(imgs[name][i], cv2.COLOR_RGB2BGR))
    return 0


if __name__ == "__main__":
    sys.exit(main())
