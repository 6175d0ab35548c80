"""The forecast's inputs hash of a project with a large DSM: the first hash reads every input
file; later ones take each unchanged file's digest from ``cache/input_digests.json``.

Both in one run, on a scratch copy of the sample with its DSM replaced by ``--dsm-mb`` MB of
random bytes (the hash reads bytes; it does not open the raster). The first hash after each
rewrite of the DSM against the hashes that follow it.

    .venv/bin/python benchmarks/bench_inputs_hash.py [--dsm-mb 512] [--runs 3]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from geoloc_studio.forecast import inputs
from geoloc_studio.project import Project

SAMPLE = Path(__file__).resolve().parent.parent / "sample_projects" / "urban_canyon"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dsm-mb", type=int, default=512)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory(prefix="bench_inputs_hash_") as tmp:
        root = Path(tmp) / "project"
        shutil.copytree(SAMPLE, root, ignore=shutil.ignore_patterns("cache", "drives", "maps"))
        first, later = [], []
        for _ in range(args.runs):
            with open(root / "dsm.tif", "wb") as f:
                for _ in range(args.dsm_mb):
                    f.write(os.urandom(1 << 20))
            time.sleep(inputs.SETTLED_S)  # a DSM that has settled, as a survey's tiles have
            project = Project.load(root, crs_later=True)
            t = time.perf_counter()
            inputs.inputs_hash(project)
            first.append(time.perf_counter() - t)
            for _ in range(3):
                t = time.perf_counter()
                inputs.inputs_hash(project)
                later.append(time.perf_counter() - t)
    a, b = statistics.median(first), statistics.median(later)
    print(f"inputs hash with a {args.dsm_mb} MB DSM (wall, medians of {args.runs} and {3 * args.runs}):")
    print(f"  first (every file read)      {1e3 * a:8.1f} ms")
    print(f"  later (digests kept)         {1e3 * b:8.1f} ms")
    print(f"  ratio later / first          {b / a:.4f}x")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
