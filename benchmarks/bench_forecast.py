"""Full forecast of the sample project (3 km at 5 m, 2 deg, 500 m, 24 h at 5 min, 4 constellations):
seconds per stage of one run, then peak memory in a second run under tracemalloc.

    /work/venv/bin/python benchmarks/bench_forecast.py
"""

from __future__ import annotations

import resource
import shutil
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from geoloc_studio.forecast import load_cached, run_forecast
from geoloc_studio.project import Project

SAMPLE = Path(__file__).resolve().parents[1] / "sample_projects" / "urban_canyon"


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "urban_canyon"
        shutil.copytree(SAMPLE, root, ignore=shutil.ignore_patterns("cache", "drives"))
        project = Project.load(root)
        stages: list[tuple[float, str]] = []
        t0 = time.perf_counter()

        def progress(fraction: float, message: str) -> None:
            key = message.split(":")[0]
            if not stages or stages[-1][1] != key:
                stages.append((time.perf_counter() - t0, key))

        t0 = time.perf_counter()
        result = run_forecast(project, progress=progress, use_cache=False)
        total = time.perf_counter() - t0
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        # Peak memory in a second run: tracemalloc slows numpy's allocations and Python down too
        # much to time the same run.
        tracemalloc.start()
        t0 = time.perf_counter()
        run_forecast(project, use_cache=False)
        traced_s = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        print(f"samples {result.n_samples}, azimuths {result.azimuths_deg.size}, epochs {result.n_epochs}, "
              f"satellites {result.sat_name.size}")
        for (t_a, name), nxt in zip(stages, [s[0] for s in stages[1:]] + [total]):
            print(f"  {name:22s} {nxt - t_a:6.2f} s")
        print(f"forecast total    {total:6.2f} s  (target < 10 s on 2 cores; first run in this process, numba kernel "
              f"loaded from its cache)")
        print(f"peak memory       {peak / 1e6:6.0f} MB traced by tracemalloc (numpy included; second run, "
              f"{traced_s:.1f} s under tracing), max RSS {rss:.0f} MB after the first run")
        t0 = time.perf_counter()
        cached = load_cached(project)
        print(f"cache reload      {time.perf_counter() - t0:6.3f} s ({(root / 'cache' / 'forecast.npz').stat().st_size / 1e6:.1f} MB)")
        t0 = time.perf_counter()
        for i in range(0, cached.n_samples, 10):
            cached.sky_tracks(i)
        print(f"sky_tracks        {(time.perf_counter() - t0) / len(range(0, cached.n_samples, 10)) * 1e3:6.1f} ms per call")
        print(f"segments          {[(s.id, round(s.start_m), round(s.end_m)) for s in result.segments]}")
        print(f"denied            {result.denied_length_m:.0f} m of {result.route_length_m:.0f} m; "
              f"availability min {np.min(result.availability):.2f}")


if __name__ == "__main__":
    main()
