"""Satellite az/el on the sample project's route: vectorised (one SGP4 pass, every sample's own
ENU frame) vs the obvious per-sample Skyfield loop `(sat - wgs84.latlon(...)).at(t).altaz()`
(one call per sample and satellite, t the whole epoch vector), on the shared real element sets.

    /work/venv/bin/python benchmarks/bench_satellites.py [--samples N] [--loop-budget-s 90]

By default every route sample of sample_projects/urban_canyon (5 m spacing) at the antenna
height of the forecast (DTM + 1.5 m), 24 h at 5 min. The loop shares no work between samples,
so when running it on all of them would take longer than --loop-budget-s it is timed on an
evenly spread subset and scaled linearly (said in the output). The vectorised path runs three
times and the best counts; the VM's slow first touch of fresh memory is timed on its own first.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from skyfield.api import EarthSatellite, wgs84

from geoloc_studio.project import Project
from geoloc_studio.route import load_project_route
from geoloc_studio.satellites import azel_deg, load_elements, satellite_ecef_m, skyfield_times
from geoloc_studio.satellites.azel import timescale
from geoloc_studio.terrain import open_dsm

SAMPLE = Path(__file__).resolve().parents[1] / "sample_projects" / "urban_canyon"


def skyfield_loop(earth_sats, t, lat, lon, h):
    """(el, az) degrees (k, s, e) by the per-sample loop."""
    el = np.empty((lat.size, len(earth_sats), len(t)))
    az = np.empty_like(el)
    for k in range(lat.size):
        obs = wgs84.latlon(lat[k], lon[k], elevation_m=h[k])
        for i, sat in enumerate(earth_sats):
            alt, azi, _ = (sat - obs).at(t).altaz()
            el[k, i], az[k, i] = alt.degrees, azi.degrees
    return el, az


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=0, help="route samples to use (default: all)")
    ap.add_argument("--loop-budget-s", type=float, default=90.0)
    args = ap.parse_args()

    project = Project.load(SAMPLE)
    route = load_project_route(project)
    idx = np.arange(len(route)) if args.samples <= 0 else np.linspace(0, len(route) - 1, args.samples).astype(int)
    with open_dsm(project.resolve(project.model.inputs.dtm)) as m:
        x, y = route.x_m[idx], route.y_m[idx]
        ground = m.read((x.min() - 5, y.min() - 5, x.max() + 5, y.max() + 5)).sample(x, y)
    lon, lat = route.lon_deg[idx], route.lat_deg[idx]
    h = ground + project.model.forecast.antenna_height_m
    f = project.model.forecast
    times = np.arange(np.datetime64(f.start_utc.replace(tzinfo=None)), np.datetime64(f.end_utc.replace(tzinfo=None))
                      + np.timedelta64(1, "s"), np.timedelta64(int(f.step_s), "s")).astype("datetime64[s]")
    sats, _ = load_elements(sorted((SAMPLE / "tle").glob("*.txt")))
    n = idx.size
    print(f"{len(sats)} satellites x {times.size} epochs x {n} route samples "
          f"({n * len(sats) * times.size / 1e6:.1f} M directions)")
    azel_deg(lon[:1], lat[:1], h[:1], satellite_ecef_m(sats, times[:2]))  # warm-up: timescale, imports

    # This VM hands out memory it has never touched slowly (~0.3 GB/s); measured on its own so
    # that it is not mistaken for compute (the loop writes its results into the same amount).
    t0 = time.perf_counter()
    touch = np.ones((2, n, times.size, len(sats)))
    t_touch = time.perf_counter() - t0
    del touch
    runs = []
    for _ in range(3):
        az = el = None  # free the previous run's result first
        t0 = time.perf_counter()
        ecef = satellite_ecef_m(sats, times)
        t_sgp4 = time.perf_counter() - t0
        az, el = azel_deg(lon, lat, h, ecef)
        runs.append((time.perf_counter() - t0, t_sgp4))
    t_vec, t_sgp4 = min(runs)

    ts = timescale()
    t = skyfield_times(times)
    earth_sats = [EarthSatellite.from_satrec(s.satrec, ts) for s in sats]
    t0 = time.perf_counter()
    skyfield_loop(earth_sats, t, lat[:3], lon[:3], h[:3])
    per_sample = (time.perf_counter() - t0) / 3
    n_loop = n if per_sample * n <= args.loop_budget_s else max(3, int(args.loop_budget_s / per_sample))
    sub = np.linspace(0, n - 1, n_loop).astype(int)
    t0 = time.perf_counter()
    ref_el, ref_az = skyfield_loop(earth_sats, t, lat[sub], lon[sub], h[sub])
    t_loop_sub = time.perf_counter() - t0
    t_loop = t_loop_sub / n_loop * n

    d_el = np.abs(el[sub] - ref_el).max()
    up = ref_el > 0
    d_az = np.abs((az[sub] - ref_az + 180) % 360 - 180)[up].max()
    print(f"first touch of {2 * az.nbytes / 1e6:.0f} MB (the size of the az/el result): {t_touch:.3f} s, not counted")
    print(f"vectorised runs   {' '.join(f'{r[0]:.3f}' for r in runs)} s (the best is used)")
    print(f"vectorised        {t_vec:8.3f} s  ({t_sgp4:.3f} s SGP4 + frames for all epochs, "
          f"{(t_vec - t_sgp4) / n * 1e3:.2f} ms per sample for its az/el)  = {t_vec / n * 1e3:.2f} ms per sample")
    if n_loop == n:
        print(f"Skyfield loop     {t_loop:8.3f} s  ({n * len(sats)} altaz calls) = {t_loop / n * 1e3:.1f} ms per sample")
    else:
        print(f"Skyfield loop     {t_loop:8.3f} s  scaled linearly from {t_loop_sub:.1f} s on {n_loop} of the {n} "
              f"samples (evenly spread; the loop shares no work between samples) = {t_loop / n * 1e3:.1f} ms per sample")
    print(f"speed-up          {t_loop / t_vec:8.0f}x  (target >= 50x; {t_loop / max(r[0] for r in runs):.0f}x against "
          f"the slowest run)")
    print(f"max |d elevation| {d_el:.1e} deg, max |d azimuth| (above 0 deg) {d_az:.1e} deg over "
          f"{n_loop} x {len(sats)} x {times.size} directions (limit 0.01)")


if __name__ == "__main__":
    main()
