"""`geoloc-studio horizon` on many points as a whole process, against the naive 0.5 m ray march as a
whole process doing the same job (read the points and the DSM, the same robust ground, march every
ray at 0.5 m with nearest-cell heights, write the same CSV with an f-string per row).

Both are timed as subprocesses from start to exit (wall, and user+sys CPU of the child), so
imports, the numba cache load, reading and writing count. The product's run is repeated with
``NUMBA_NUM_THREADS=1`` to show what the parallel kernel adds, and its CSV is compared byte for
byte with the one-thread run (the parallel kernel must be bit-identical to the serial one).

    .venv/bin/python benchmarks/bench_horizon_cli.py [--points 4000] [--repeat 1]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_projects" / "urban_canyon"
CLI = Path(sys.executable).with_name("geoloc-studio")


def naive_process(dsm_path: str, points_path: str, out_path: str, step_deg: float = 2.0, max_m: float = 500.0) -> None:
    """The baseline job, run in its own process by ``--as-naive``."""
    from geoloc_studio.cli.cmd_horizon import _read_points
    from geoloc_studio.terrain import grid_convergence_deg, open_dsm, robust_ground_m
    from geoloc_studio.terrain.reference import march_horizon_deg

    ids, x, y, _ = _read_points(points_path)
    pad = max_m + 10.0
    with open_dsm([dsm_path]) as mosaic:
        dsm = mosaic.read((x.min() - pad, y.min() - pad, x.max() + pad, y.max() + pad))
    z0 = robust_ground_m(dsm, x, y) + 1.5
    conv = grid_convergence_deg(dsm.crs, x, y)
    az = np.arange(0.0, 360.0 - 1e-9, step_deg)
    with open(out_path, "w") as out:
        out.write("id,azimuth_deg,horizon_deg\n")
        for i, pid in enumerate(ids):
            h = march_horizon_deg(dsm, x[i], y[i], z0[i], az, conv[i], max_m, 0.5)
            out.write("".join(f"{pid},{a:g},{'' if np.isnan(v) else f'{v:.3f}'}\n" for a, v in zip(az, h)))


def timed_process(cmd: list[str], env: dict | None = None) -> tuple[float, float]:
    """(wall s, user+sys CPU s) of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env={**os.environ, **(env or {})})
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=4000)
    ap.add_argument("--repeat", type=int, default=1, help="runs of the product's process (best kept)")
    ap.add_argument("--as-naive", nargs=3, metavar=("DSM", "POINTS", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.as_naive:
        naive_process(*args.as_naive)
        return

    from geoloc_studio.route import read_route, resample

    line = read_route(SAMPLE / "route.geojson", crs="EPSG:27700")
    samples = resample(line, line.length_m / (args.points - 0.5))
    dsm = str(SAMPLE / "dsm.tif")
    print(f"load average at start: {' '.join(f'{v:.1f}' for v in os.getloadavg())} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        pts = Path(tmp) / "points.csv"
        pts.write_text("id,x,y\n" + "".join(f"p{i},{x:.3f},{y:.3f}\n" for i, (x, y) in
                                            enumerate(zip(samples.x_m[:args.points], samples.y_m[:args.points]))))
        cmd = [str(CLI), "horizon", dsm, str(pts), "-o"]
        subprocess.run([*cmd, str(Path(tmp) / "warm.csv")], check=True, stdout=subprocess.DEVNULL)  # fills the numba cache
        par = [timed_process([*cmd, str(Path(tmp) / "par.csv")]) for _ in range(args.repeat)]
        ser = [timed_process([*cmd, str(Path(tmp) / "ser.csv")], {"NUMBA_NUM_THREADS": "1"}) for _ in range(args.repeat)]
        naive = timed_process([sys.executable, __file__, "--as-naive", dsm, str(pts), str(Path(tmp) / "naive.csv")])
        same = (Path(tmp) / "par.csv").read_bytes() == (Path(tmp) / "ser.csv").read_bytes()
    best_par, best_ser = min(par), min(ser)
    print(f"{args.points} points x 180 azimuths, 500 m, sample DSM (1 m)")
    print(f"{'process':44s} {'wall s':>8s} {'cpu s':>8s}")
    print(f"{'geoloc-studio horizon (numba, all cores)':44s} {best_par[0]:8.2f} {best_par[1]:8.2f}")
    print(f"{'geoloc-studio horizon (NUMBA_NUM_THREADS=1)':44s} {best_ser[0]:8.2f} {best_ser[1]:8.2f}")
    print(f"{'naive 0.5 m ray march':44s} {naive[0]:8.2f} {naive[1]:8.2f}")
    print(f"speed-up vs naive, whole processes: {naive[0] / best_par[0]:.1f}x wall, {naive[1] / best_par[1]:.1f}x cpu "
          f"(target >= 8x); all cores vs one thread: {best_ser[0] / best_par[0]:.2f}x wall")
    print(f"parallel CSV identical to the one-thread CSV: {same}")
    print(f"load average at end: {' '.join(f'{v:.1f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
