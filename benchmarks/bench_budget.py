"""The per-unit costs behind the time budgets (geoloc_studio/budget.py), measured on the sample
project's real kernels, printed next to the constants the commands use (ratio measured/constant:
above 1 means this machine is slower than the estimate assumes).

    .venv/bin/python benchmarks/bench_budget.py
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from geoloc_studio import budget
from geoloc_studio.forecast.pipeline import _epochs
from geoloc_studio.forecast.visibility import visible_and_dop
from geoloc_studio.project import Project
from geoloc_studio.route import read_route, resample
from geoloc_studio.satellites import load_elements, satellite_ecef_m
from geoloc_studio.terrain import horizon_masks, open_dsm, robust_ground_m

SAMPLE = Path(__file__).resolve().parents[1] / "sample_projects" / "urban_canyon"


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main() -> None:
    print(f"load average at start: {' '.join(f'{v:.1f}' for v in os.getloadavg())} on {os.cpu_count()} cores")
    p = Project.load(SAMPLE)
    f = p.model.forecast
    route = resample(read_route(p.resolve(p.model.inputs.route.path), p.model.inputs.route.layer, p.model.crs),
                     f.sample_spacing_m)
    sats, _ = load_elements([p.resolve(e) for e in p.model.inputs.elements], strict=True)
    times = _epochs(f)
    pad = f.max_distance_m + 10
    with open_dsm([p.resolve(d) for d in p.model.inputs.dsm], crs=p.model.crs) as mosaic:
        dsm = mosaic.read((route.x_m.min() - pad, route.y_m.min() - pad, route.x_m.max() + pad, route.y_m.max() + pad))
        cells = budget.ray_cells(f.max_distance_m, mosaic.cell_m, mosaic.bounds)
    z = robust_ground_m(dsm, route.x_m, route.y_m) + f.antenna_height_m
    n, e, s, a = len(route), times.size, len(sats), round(360 / f.azimuth_step_deg)
    horizon_masks(dsm, route.x_m[:2], route.y_m[:2], z[:2], f.azimuth_step_deg, f.max_distance_m)  # numba loaded
    t_h, masks = timed(lambda: horizon_masks(dsm, route.x_m, route.y_m, z, f.azimuth_step_deg, f.max_distance_m))
    t_s, ecef = timed(lambda: satellite_ecef_m(sats, times))
    const = np.array([x.constellation for x in sats])
    present = [c for c in ("gps", "galileo", "glonass", "beidou") if (const == c).any()]
    t_v, _ = timed(lambda: visible_and_dop(route.lon_deg, route.lat_deg, z, ecef, const, np.ones(s, bool), present,
                                           np.nan_to_num(masks.horizon_deg), f.azimuth_step_deg,
                                           f.elevation_cutoff_deg))
    from geoloc_studio.cli.main import main as cli

    with tempfile.TemporaryDirectory() as tmp:
        week = ["--start", "2022-02-04T06:00:00Z", "--end", "2022-02-11T06:00:00Z", "--step-s", "60"]
        t_c, _ = timed(lambda: cli(["satellites", *map(str, p.resolve(p.model.inputs.elements[0]).parent.glob("*.txt")),
                                    "--lat", "51.51", "--lon", "-0.12", *week, "-o", f"{tmp}/s.csv"]))
    n_week = 7 * 1440 + 1
    print(f"sample: {n} samples, {a} azimuths x {cells:.0f} ray cells, {e} epochs, {s} satellites")
    rows = [("horizon masks", t_h / (n * a * cells), budget.RAY_CELL),
            ("SGP4 + ITRS", t_s / (s * e), budget.SGP4),
            ("visibility + DOP", t_v / (n * e * s), budget.SKY_TEST),
            ("satellites command, 7 days at 60 s", t_c / (s * n_week), budget.SATELLITES_ROW)]
    for name, measured, cost in rows:
        print(f"  {name:36s} {measured:9.3g} s per {cost.unit:24s} constant {cost.seconds:9.3g} s  "
              f"ratio {measured / cost.seconds:5.2f}")
    print(f"  whole forecast estimate {budget.forecast_work(n, a, cells, e, s).seconds:.1f} s vs measured kernels "
          f"{t_h + t_s + t_v:.1f} s (TASK_SKY_TEST, KEYFRAME, KEYFRAME_PAIR: see their sources in budget.py)")


if __name__ == "__main__":
    main()
