"""Numbers to plan by: road-network forecast throughput on a dask LocalCluster at 1 and 2 workers.

Workload: the Helsinki sample (OSM extract, DSM extruded from its buildings), the chosen highway
classes, with the project's forecast settings (24 h at 5 min, 4 constellations, 5 m samples,
2 deg / 500 m horizons). For each worker count: wall time, route-km per worker-hour (wall), route-km
per worker CPU-hour (what a dedicated core would do: the machine is shared), the scaling ratio
(wall at 1 worker / wall at 2) and the peak RSS of a worker. Then the UK estimate: 400,000 km on 32
workers from the measured per-CPU-hour rate and the measured 1 -> 2 scaling efficiency.

    .venv/bin/python benchmarks/bench_scale.py [--highways primary] [--tile-m 250]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_projects" / "helsinki"
UK_KM, UK_WORKERS = 400_000.0, 32


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--highways", default="primary")
    ap.add_argument("--tile-m", type=float, default=250.0)
    ap.add_argument("--workers", default="1,2")
    args = ap.parse_args()

    from geoloc_studio.forecast.network import forecast_network
    from geoloc_studio.project import Project

    project = Project.load(SAMPLE)
    settings = project.model.forecast
    dsm = [project.resolve(p) for p in project.model.inputs.dsm]
    tle = [project.resolve(p) for p in project.model.inputs.elements]
    highways = tuple(args.highways.split(","))
    print(f"load average at start: {' '.join(f'{v:.1f}' for v in os.getloadavg())} on {os.cpu_count()} cores")
    runs = {}
    for n in (int(v) for v in args.workers.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            s = forecast_network(SAMPLE / "Helsinki.osm.pbf", dsm, tle, Path(tmp) / "net.gpkg", settings,
                                 crs=project.model.crs, highways=highways, tile_m=args.tile_m, workers=n)
        runs[n] = s
        km = s.length_m / 1000.0
        print(f"{n} worker(s): {s.edges} edges, {km:.2f} km, {s.samples} samples, {s.tasks} tasks; wall {s.seconds:.1f} s, "
              f"worker CPU {s.worker_cpu_s:.1f} s; {km / (s.seconds / 3600 * n):.1f} km per worker-hour (wall), "
              f"{km / (s.worker_cpu_s / 3600):.1f} km per worker CPU-hour; peak worker RSS {s.peak_worker_rss_mb:.0f} MB; "
              f"load {os.getloadavg()[0]:.1f}")
    if 1 in runs and 2 in runs:
        one, two = runs[1], runs[2]
        scaling = one.seconds / two.seconds
        efficiency = scaling / 2.0
        rate = one.length_m / 1000.0 / (one.worker_cpu_s / 3600)
        hours_ideal = UK_KM / (rate * UK_WORKERS)
        hours = UK_KM / (rate * UK_WORKERS * min(efficiency, 1.0))
        print(f"scaling 1 -> 2 workers: {scaling:.2f}x wall (efficiency {100 * efficiency:.0f} %, measured on 2 cores "
              f"shared with other jobs)")
        print(f"UK estimate: {UK_KM:,.0f} km / ({rate:.1f} km per worker CPU-hour x {UK_WORKERS} workers) = "
              f"{hours_ideal:.1f} h with dedicated cores and perfect scaling; {hours:.1f} h at the measured "
              f"{100 * min(efficiency, 1.0):.0f} % efficiency (goal < 1 h)")


if __name__ == "__main__":
    main()
