"""Satellite az/el: vectorised (one SGP4 pass, every sample's own ENU frame) vs a per-sample
Skyfield loop `(sat - wgs84.latlon(...)).at(t).altaz()` on the shared real element sets.

    /work/venv/bin/python benchmarks/bench_satellites.py [--samples 10]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from skyfield.api import EarthSatellite, wgs84

from geoloc_studio.satellites import azel_deg, load_elements, satellite_ecef_m, skyfield_times
from geoloc_studio.satellites.azel import timescale

SETS = sorted((Path(__file__).resolve().parents[1] / "sample_projects" / "urban_canyon" / "tle").glob("*.txt"))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=20)
    args = ap.parse_args()
    sats, _ = load_elements(SETS)
    times = np.arange(np.datetime64("2022-02-04T06:00:00"), np.datetime64("2022-02-05T06:00:01"), np.timedelta64(300, "s"))
    rng = np.random.default_rng(0)
    lat = 51.51 + rng.uniform(-0.01, 0.01, args.samples)
    lon = -0.10 + rng.uniform(-0.015, 0.015, args.samples)
    h = 15.0 + rng.uniform(0, 5, args.samples)
    print(f"{len(sats)} satellites x {times.size} epochs x {args.samples} samples")
    azel_deg(lon[:1], lat[:1], h[:1], satellite_ecef_m(sats, times[:2]))  # warm-up: timescale, imports

    t0 = time.perf_counter()
    az, el = azel_deg(lon, lat, h, satellite_ecef_m(sats, times))
    t_vec = time.perf_counter() - t0

    ts = timescale()
    t = skyfield_times(times)
    earth_sats = [EarthSatellite.from_satrec(s.satrec, ts) for s in sats]
    t0 = time.perf_counter()
    ref_el = np.empty_like(el)
    ref_az = np.empty_like(az)
    for k in range(args.samples):
        obs = wgs84.latlon(lat[k], lon[k], elevation_m=h[k])
        for i, sat in enumerate(earth_sats):
            alt, azi, _ = (sat - obs).at(t).altaz()
            ref_el[k, i], ref_az[k, i] = alt.degrees, azi.degrees
    t_loop = time.perf_counter() - t0

    d_el = np.abs(el - ref_el).max()
    d_az = np.abs((az - ref_az + 180) % 360 - 180)[ref_el > 0].max()
    print(f"vectorised        {t_vec:8.3f} s")
    print(f"Skyfield loop     {t_loop:8.3f} s  ({args.samples * len(sats)} altaz calls)")
    print(f"speed-up          {t_loop / t_vec:8.0f}x  (target >= 50x)")
    print(f"max |d elevation| {d_el:.2e} deg, max |d azimuth| (above 0 deg) {d_az:.2e} deg  (limit 0.01)")

    big = 622
    t0 = time.perf_counter()
    ecef = satellite_ecef_m(sats, times)
    for start in range(0, big, 16):
        n = min(16, big - start)
        azel_deg(np.full(n, -0.1), np.full(n, 51.51), np.full(n, 15.0), ecef)
    t_big = time.perf_counter() - t0
    print(f"vectorised, {big} samples (the sample route): {t_big:.2f} s; the loop would take "
          f"~{t_loop / args.samples * big:.0f} s")


if __name__ == "__main__":
    main()
