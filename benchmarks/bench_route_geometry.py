"""Projection onto the route: `route.geometry.project_onto_route` (k-d tree candidates, proved
exact by a distance bound) vs the exhaustive projection onto every segment (what mapping used to
run), on the sample route and on a generated route of another kind.

    .venv/bin/python benchmarks/bench_route_geometry.py [--points 20000] [--repeat 3]

Points are GNSS-like: along the route with 0-8 m of lateral scatter, plus 2 % far off it
(which the bound sends to the exhaustive search). Prints the best of ``--repeat`` runs for each
method, the ratio, and the largest difference in distance and chainage between the two.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from geoloc_studio.project import Project
from geoloc_studio.route import load_project_route, project_onto_route

SAMPLE = Path(__file__).resolve().parents[1] / "sample_projects" / "urban_canyon"


def exhaustive(p: np.ndarray, route: np.ndarray, chunk: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Chainage and distance of each point's nearest route point, over every segment."""
    a, d = route[:-1], np.diff(route, axis=0)
    len2 = np.maximum((d**2).sum(1), 1e-12)
    cum = np.concatenate([[0.0], np.cumsum(np.sqrt(len2))])
    chain, dist = np.empty(len(p)), np.empty(len(p))
    for s in range(0, len(p), chunk):  # chunks keep the (n, m, 2) temporaries in memory
        q = p[s:s + chunk]
        t = np.clip(((q[:, None, :] - a[None]) * d[None]).sum(2) / len2[None], 0.0, 1.0)
        dd = np.linalg.norm(q[:, None, :] - (a[None] + t[..., None] * d[None]), axis=2)
        seg = dd.argmin(1)
        rows = np.arange(len(q))
        chain[s:s + chunk] = cum[seg] + t[rows, seg] * np.sqrt(len2[seg])
        dist[s:s + chunk] = dd[rows, seg]
    return chain, dist


def gnss_like(route: np.ndarray, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    seg = np.diff(route, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(length)])
    s = rng.uniform(0, cum[-1], n)
    x, y = np.interp(s, cum, route[:, 0]), np.interp(s, cum, route[:, 1])
    p = np.stack([x, y], 1) + rng.normal(0.0, 3.0, (n, 2)).clip(-8, 8)
    far = rng.random(n) < 0.02
    p[far] += rng.normal(0.0, 300.0, (int(far.sum()), 2))
    return p


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def run(name: str, route: np.ndarray, n: int, repeat: int) -> None:
    p = gnss_like(route, n, seed=7)
    got = project_onto_route(p, route)
    chain, dist = exhaustive(p, route)
    unique = np.abs(got.distance_m - dist) < 1e-9
    t_tree = best_of(lambda: project_onto_route(p, route), repeat)
    t_all = best_of(lambda: exhaustive(p, route), repeat)
    length = float(np.hypot(*np.diff(route, axis=0).T).sum())
    print(f"{name}: {len(route) - 1} segments, {length:,.0f} m, {n} points")
    print(f"  project_onto_route   {t_tree * 1e3:8.1f} ms")
    print(f"  exhaustive (baseline){t_all * 1e3:8.1f} ms   ratio {t_all / t_tree:5.1f}x")
    print(f"  max |distance diff| {np.abs(got.distance_m - dist).max():.2e} m; "
          f"max |chainage diff| where the nearest segment is unique {np.abs(got.chainage_m - chain)[unique].max():.2e} m")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    sample = load_project_route(Project.load(SAMPLE)).xy_m
    run("urban_canyon route (5 m samples)", sample, args.points, args.repeat)
    # Another kind: a rural road of long straights and tight hairpins, irregular vertex spacing.
    rng = np.random.default_rng(3)
    heading = np.cumsum(rng.choice([0.0, 0.0, 0.0, 2.6, -2.6], 400) + rng.normal(0, 0.05, 400))
    steps = rng.choice([2.0, 15.0, 120.0], 400)[:, None] * np.stack([np.sin(heading), np.cos(heading)], 1)
    run("generated hairpin road", np.cumsum(np.vstack([[0.0, 0.0], steps]), axis=0), args.points, args.repeat)


if __name__ == "__main__":
    main()
