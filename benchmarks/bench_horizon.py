"""Horizon masks: the product's exact cell traversal (numba) vs the obvious per-point ray march
(numpy, 0.5 m steps, nearest cell) and GRASS r.horizon, with accuracies against references
computed from the vectors the sample DSM is rasterised from (not the raster):

* "polygons": the exact horizon of the building prisms (``buildings.geojson``) over flat ground
  at the antenna's ground height. The DSM also holds the generator's trees and sloping ground,
  so every raster method "errs" wherever it sees a tree.
* "scene": the whole vector scene: the building prisms exactly, plus the generator's analytic
  tree crowns (h (1 - (d/r)^2)^2 on the ground, sampled every ~4 cm along each chord) and its
  analytic ground (every 0.5 m); sampling 5x finer moves it by < 0.005 deg.

A third check re-runs both methods on a DSM rasterised without trees, against the polygons.
The numba kernel's one-off JIT compile is timed separately (in a subprocess with an empty
cache) and not counted in the ratio.

    /work/venv/bin/python benchmarks/bench_horizon.py [--points 120] [--grass-points 8] [--repeat 3]
"""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rasterio

from geoloc_samples import urban_canyon
from geoloc_samples.city import load_buildings
from geoloc_studio.project import Project
from geoloc_studio.route import load_project_route
from geoloc_studio.terrain import DsmWindow, curvature_drop_m, grid_convergence_deg, horizon_masks, open_dsm
from geoloc_studio.terrain.reference import march_horizon_deg, polygon_horizon_deg

SAMPLE = Path(__file__).resolve().parents[1] / "sample_projects" / "urban_canyon"
STEP_DEG, MAX_M, ANTENNA_M = 2.0, 500.0, 1.5


def accuracy(h: np.ndarray, ref: np.ndarray) -> str:
    err = np.abs(h - ref)
    return f"{np.median(err):6.3f} {np.percentile(err, 95):6.3f} {np.mean(h - ref):+7.3f}"


def stats(name: str, h: np.ndarray, refs: list[np.ndarray], seconds: float, n_points: int) -> None:
    print(f"{name:30s} {seconds:7.3f} s {seconds / n_points * 1e3:6.2f} ms/pt  "
          + "   ".join(accuracy(h, r) for r in refs))


def scene_tangent(trees: np.ndarray, x: float, y: float, z0: float, azimuths_deg, conv_deg: float, max_d: float,
                  ground_step_m: float = 0.5, chord_samples: int = 201) -> np.ndarray:
    """Highest tangent per azimuth over the generator's analytic ground and tree crowns."""
    b = np.radians(np.asarray(azimuths_deg) - conv_deg)
    ux, uy = np.sin(b), np.cos(b)
    gx0, gy0 = urban_canyon.ORIGIN_XY_M
    d = np.arange(1, int(max_d / ground_step_m) + 1) * ground_step_m
    gz = urban_canyon.ground_elevation_m(x + ux[:, None] * d - gx0, y + uy[:, None] * d - gy0)
    best = ((gz - z0 - curvature_drop_m(d)) / d).max(axis=1)
    rel = trees[:, :2] - (x, y)
    near = np.hypot(*rel.T) < max_d + trees[:, 3]
    t, rel = trees[near], rel[near]
    along = rel[:, 0][None, :] * ux[:, None] + rel[:, 1][None, :] * uy[:, None]  # (azimuths, trees)
    perp2 = (rel**2).sum(axis=1)[None, :] - along**2
    r2 = (t[:, 3] ** 2)[None, :]
    ai, ti = np.nonzero((perp2 < r2) & (along + t[:, 3] > 0) & (along - t[:, 3] < max_d))
    if ai.size:
        half = np.sqrt(r2[0, ti] - perp2[ai, ti])
        s = np.linspace(-1.0, 1.0, chord_samples)[None, :] * half[:, None]
        dd = along[ai, ti][:, None] + s
        crown = t[ti, 2][:, None] * (1.0 - (perp2[ai, ti][:, None] + s**2) / r2[0, ti][:, None]) ** 2
        surface = urban_canyon.ground_elevation_m(x + ux[ai][:, None] * dd - gx0, y + uy[ai][:, None] * dd - gy0) + crown
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where((dd > 0) & (dd <= max_d), (surface - z0 - curvature_drop_m(dd)) / dd, -np.inf)
        np.maximum.at(best, ai, f.max(axis=1))
    return best


def grass_horizon(dsm_path: Path, xs, ys, z0s, work: Path) -> tuple[np.ndarray, float]:
    """r.horizon at each point (one call a point), observer cells raised to the antenna height."""
    with rasterio.open(dsm_path) as ds:
        z = ds.read(1)
        profile = ds.profile
        rows, cols = rasterio.transform.rowcol(ds.transform, xs, ys)
    for r, c, z0 in zip(rows, cols, z0s):
        z[r, c] = z0  # r.horizon has no observer height
    raised = work / "raised.tif"
    with rasterio.open(raised, "w", **profile) as out:
        out.write(z, 1)
    db = work / "grassdb"
    subprocess.run(["grass", "-c", str(raised), str(db / "loc"), "--exec", "r.in.gdal", f"input={raised}", "output=dsm"],
                   check=True, capture_output=True)
    result = []
    t0 = time.perf_counter()
    for k, (x, y) in enumerate(zip(xs, ys)):
        out = work / f"h{k}.csv"
        subprocess.run(["grass", str(db / "loc" / "PERMANENT"), "--exec", "r.horizon", "-d", "-c", "elevation=dsm",
                        f"coordinates={x},{y}", f"step={STEP_DEG}", f"maxdistance={MAX_M}", f"file={out}"],
                       check=True, capture_output=True)
        rows_ = list(csv.DictReader(out.open()))
        az = np.array([float(r["azimuth"]) for r in rows_]) % 360.0
        h = np.array([float(r["horizon_height"]) for r in rows_])
        result.append(h[np.argsort(az)][: int(360 / STEP_DEG)])
    return np.array(result), time.perf_counter() - t0


COLD_CALL = """
import time
t0 = time.perf_counter()
import numpy as np
from rasterio.transform import from_origin
from pyproj import CRS
from geoloc_studio.terrain import DsmWindow, horizon_masks
t1 = time.perf_counter()
horizon_masks(DsmWindow(np.zeros((64, 64), np.float32), from_origin(0, 64, 1, 1), CRS.from_epsg(27700)), [32.0], [32.0], 1.5)
print(time.perf_counter() - t1)
"""


def timed(fn, repeat: int):
    """(result, best time, all times) of ``repeat`` calls: the best is the least disturbed by other jobs."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return result, min(times), times


def compile_seconds() -> float:
    """First call in a fresh process with an empty numba cache: JIT compile of the kernel."""
    with tempfile.TemporaryDirectory() as cache:
        out = subprocess.run([sys.executable, "-c", COLD_CALL], env={**os.environ, "NUMBA_CACHE_DIR": cache},
                             check=True, capture_output=True, text=True).stdout
    return float(out.split()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=120)
    ap.add_argument("--grass-points", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3, help="time each method this many times, keep the best")
    args = ap.parse_args()

    project = Project.load(SAMPLE)
    route = load_project_route(project)
    idx = np.linspace(0, len(route) - 1, args.points).astype(int)
    x, y = route.x_m[idx], route.y_m[idx]
    pad = MAX_M + 10
    with open_dsm(project.resolve(project.model.inputs.dsm[0])) as m:
        dsm = m.read((x.min() - pad, y.min() - pad, x.max() + pad, y.max() + pad))
    with open_dsm(project.resolve(project.model.inputs.dtm)) as m:
        ground = m.read((x.min() - 5, y.min() - 5, x.max() + 5, y.max() + 5)).sample(x, y)
    z0 = ground + ANTENNA_M
    conv = grid_convergence_deg(dsm.crs, x, y)
    buildings = load_buildings(SAMPLE / "buildings.geojson")
    rings = [b.xy_m for b in buildings]
    roofs = np.array([b.roof_m for b in buildings])
    print(f"sample DSM {dsm.z_m.shape[1]} x {dsm.z_m.shape[0]} cells of {dsm.cell_m[0]:g} m, {len(buildings)} buildings, "
          f"{args.points} route points, {360 / STEP_DEG:.0f} azimuths, {MAX_M:g} m")

    t0 = time.perf_counter()
    horizon_masks(dsm, x[:1], y[:1], z0[:1], STEP_DEG, MAX_M, convergence_deg=conv[:1])
    t_warm = time.perf_counter() - t0
    print(f"numba kernel: JIT compile {compile_seconds():.1f} s in a fresh process with an empty cache; "
          f"first call here {t_warm:.2f} s (loads the on-disk cache); not counted below")

    fast, t_fast, all_fast = timed(lambda: horizon_masks(dsm, x, y, z0, STEP_DEG, MAX_M, convergence_deg=conv),
                                   args.repeat)
    az = fast.azimuths_deg
    naive, t_naive, all_naive = timed(
        lambda: np.array([march_horizon_deg(dsm, x[i], y[i], z0[i], az, conv[i], MAX_M, 0.5) for i in range(len(x))]),
        args.repeat)
    print(f"times of {args.repeat} runs each (best is used): horizon_masks "
          + " ".join(f"{t:.3f}" for t in all_fast) + " s; naive march " + " ".join(f"{t:.3f}" for t in all_naive) + " s")

    t0 = time.perf_counter()
    polys = np.array([polygon_horizon_deg(rings, roofs, x[i], y[i], z0[i], az, conv[i], MAX_M, floor_z_m=ground[i])
                      for i in range(len(x))])
    t_exact = time.perf_counter() - t0
    city = urban_canyon.build_city()
    scene = np.array([np.maximum(polygon_horizon_deg(rings, roofs, x[i], y[i], z0[i], az, conv[i], MAX_M),
                                 np.degrees(np.arctan(scene_tangent(city.trees, x[i], y[i], z0[i], az, conv[i], MAX_M))))
                      for i in range(len(x))])

    print(f"\n{'':30s} {'':20s}  |err| vs polygons (deg)   |err| vs scene (deg)")
    print(f"{'method':30s} {'time':>9s} {'per point':>10s}  median    p95  signed   median    p95  signed")
    stats("geoloc_studio horizon_masks", fast.horizon_deg, [polys, scene], t_fast, len(x))
    stats("naive ray march 0.5 m nearest", naive, [polys, scene], t_naive, len(x))
    stats("exact polygon reference", polys, [polys, scene], t_exact, len(x))
    print(f"\nspeed-up vs naive march: {t_naive / t_fast:.1f}x  (target >= 20x)")

    # The same comparison with the trees left out of the raster: reference and DSM then hold the same things.
    grid = urban_canyon.full_grid()
    city.trees = city.trees[:0]
    bare, _ = urban_canyon.rasterise(city, grid)
    r0 = int(round((grid.south_m + grid.height * grid.cell_m - dsm.transform.f) / grid.cell_m))
    c0 = int(round((dsm.transform.c - grid.west_m) / grid.cell_m))
    bare_dsm = DsmWindow(bare[r0:r0 + dsm.z_m.shape[0], c0:c0 + dsm.z_m.shape[1]], dsm.transform, dsm.crs)
    fast_b = horizon_masks(bare_dsm, x, y, z0, STEP_DEG, MAX_M, convergence_deg=conv).horizon_deg
    naive_b = np.array([march_horizon_deg(bare_dsm, x[i], y[i], z0[i], az, conv[i], MAX_M, 0.5) for i in range(len(x))])
    print("\nDSM rasterised without the trees, vs polygons: median p95 signed (deg)")
    print(f"  geoloc_studio horizon_masks    {accuracy(fast_b, polys)}")
    print(f"  naive ray march 0.5 m nearest  {accuracy(naive_b, polys)}")

    if shutil.which("grass") and args.grass_points > 0:
        k = np.linspace(0, len(x) - 1, args.grass_points).astype(int)
        with tempfile.TemporaryDirectory() as tmp:
            g, t_grass = grass_horizon(project.resolve(project.model.inputs.dsm[0]), x[k], y[k], z0[k], Path(tmp))
        print(f"\nGRASS r.horizon on {len(k)} of the points (one process a point):")
        stats("GRASS r.horizon 8.2", g, [polys[k], scene[k]], t_grass, len(k))
        stats("geoloc_studio (same points)", fast.horizon_deg[k], [polys[k], scene[k]], t_fast / len(x) * len(k), len(k))
        print(f"speed-up vs GRASS r.horizon: {t_grass / len(k) / (t_fast / len(x)):.0f}x per point")
    elif args.grass_points > 0:
        print("\nGRASS GIS not found: r.horizon not timed")


if __name__ == "__main__":
    main()
