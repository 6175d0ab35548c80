"""Horizon masks: the product's exact cell traversal (numba) vs the obvious per-point ray march
(numpy, 0.5 m steps, nearest cell) and GRASS r.horizon, with accuracies against the exact
horizon of the building polygons (not the raster). The numba kernel's one-off JIT compile is
timed separately (in a subprocess with an empty cache) and not counted in the ratio.

    /work/venv/bin/python benchmarks/bench_horizon.py [--points 120] [--grass-points 8]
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

from geoloc_studio.project import Project
from geoloc_studio.route import load_project_route
from geoloc_studio.samples.city import load_buildings
from geoloc_studio.terrain import grid_convergence_deg, horizon_masks, open_dsm
from geoloc_studio.terrain.reference import march_horizon_deg, polygon_horizon_deg

SAMPLE = Path(__file__).resolve().parents[1] / "sample_projects" / "urban_canyon"
STEP_DEG, MAX_M, ANTENNA_M = 2.0, 500.0, 1.5


def stats(name: str, h: np.ndarray, ref: np.ndarray, seconds: float, n_points: int) -> None:
    err = np.abs(h - ref)
    print(f"{name:34s} {seconds:8.3f} s  {seconds / n_points * 1e3:7.2f} ms/point   "
          f"|err| median {np.median(err):.3f}  p95 {np.percentile(err, 95):.3f}  max {err.max():.2f} deg  "
          f"mean signed {np.mean(h - ref):+.3f}")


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

    t0 = time.perf_counter()
    fast = horizon_masks(dsm, x, y, z0, STEP_DEG, MAX_M, convergence_deg=conv)
    t_fast = time.perf_counter() - t0
    az = fast.azimuths_deg

    t0 = time.perf_counter()
    naive = np.array([march_horizon_deg(dsm, x[i], y[i], z0[i], az, conv[i], MAX_M, 0.5) for i in range(len(x))])
    t_naive = time.perf_counter() - t0

    t0 = time.perf_counter()
    exact = np.array([polygon_horizon_deg(rings, roofs, x[i], y[i], z0[i], az, conv[i], MAX_M, floor_z_m=ground[i])
                      for i in range(len(x))])
    t_exact = time.perf_counter() - t0

    print(f"\n{'method':34s} {'time':>10s}  {'per point':>13s}   accuracy vs exact polygons")
    stats("geoloc_studio horizon_masks", fast.horizon_deg, exact, t_fast, len(x))
    stats("naive ray march 0.5 m nearest", naive, exact, t_naive, len(x))
    stats("exact polygon reference", exact, exact, t_exact, len(x))
    print(f"\nspeed-up vs naive march: {t_naive / t_fast:.1f}x  (target >= 20x)")

    if shutil.which("grass") and args.grass_points > 0:
        k = np.linspace(0, len(x) - 1, args.grass_points).astype(int)
        with tempfile.TemporaryDirectory() as tmp:
            g, t_grass = grass_horizon(project.resolve(project.model.inputs.dsm[0]), x[k], y[k], z0[k], Path(tmp))
        print(f"\nGRASS r.horizon on {len(k)} of the points (one process a point):")
        stats("GRASS r.horizon 8.2", g, exact[k], t_grass, len(k))
        stats("geoloc_studio (same points)", fast.horizon_deg[k], exact[k], t_fast / len(x) * len(k), len(k))
        print(f"speed-up vs GRASS r.horizon: {t_grass / len(k) / (t_fast / len(x)):.0f}x per point")
    elif args.grass_points > 0:
        print("\nGRASS GIS not found: r.horizon not timed")


if __name__ == "__main__":
    main()
