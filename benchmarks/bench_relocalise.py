"""Relocalisation speed and rate: RelocConfig variants against the same pack and frames, in one
process, round-robin (so the machine's load falls on every variant alike).

    .venv/bin/python benchmarks/bench_relocalise.py --project DIR [--segment ID] [--drive qa] [--every 1]
    .venv/bin/python benchmarks/bench_relocalise.py --street DIR     # the test street of bench_mapping.py --keep DIR
        [--variants NAME,NAME ...] [--rounds 2] [--budget INSIDE[:OUTSIDE] [--rtk-stretch-m M]]

Prints per variant: relocalised (and how: SIFT or tracked), median / p95 / max error against the
reference, ms per frame in total and per stage (decode, SIFT, tiles, matching, PnP + checks,
tracking), the rejected poses by check; `uptime` before every round; the pack's size per 100 m
of segment. ms are the mean over the rounds; the accuracy columns are the same in every round
(seeded RANSAC, deterministic keypoints), which the script checks.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from geoloc_studio.mapping.relocalise import RelocConfig, relocalise_frames

VARIANTS = {  # name -> RelocConfig fields changed from RelocConfig()
    "fullres": {"query_scale": 1.0, "track_every": 0},  # SIFT at full resolution on every frame (the old default)
    "s0.75": {"query_scale": 0.75, "full_resolution_retry": False, "track_every": 0},
    "s0.75+retry": {"query_scale": 0.75, "track_every": 0},  # full resolution again where 0.75 places nothing
    "track2": {"query_scale": 1.0, "track_every": 2},  # SIFT on every 2nd frame, tracking between
    "track3": {"query_scale": 1.0, "track_every": 3},
    "track5": {"query_scale": 1.0, "track_every": 5},
    "s0.75+retry+track2": {"query_scale": 0.75, "track_every": 2},
    "s0.75+retry+track3": {"query_scale": 0.75, "track_every": 3},
}


def load() -> str:
    return "load {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def rebuilt_pack(project, segment_id: str, budget: str, rtk_stretch_m: float | None):
    """The project's build again from its workspace (keyframes, SfM and georef reused) with
    another point budget, into cache/bench_budget (the project's own pack is left alone)."""
    from geoloc_studio.mapping.build import BuildConfig, build_map
    from geoloc_studio.mapping.cleanup import CleanupConfig
    from geoloc_studio.mapping.jobs import build_inputs, workspace_for
    from geoloc_studio.mapping.keyframes import KeyframeConfig
    from geoloc_studio.mapping.mappack import MapPack

    inside, _, outside = budget.partition(":")
    kf = KeyframeConfig() if rtk_stretch_m is None else KeyframeConfig(min_good_stretch_m=rtk_stretch_m)
    cfg = BuildConfig(keyframes=kf, cleanup=CleanupConfig(max_points_per_100m=int(inside),
                                                          max_points_per_100m_outside=int(outside) if outside else None))
    dest = project.cache_dir / "bench_budget"
    res = build_map(build_inputs(project, segment_id, "mapping"), workspace_for(project, segment_id, "mapping"), dest, cfg)
    print(f"pack rebuilt with budget {budget} per 100 m (reused: {res.skipped})")
    return MapPack.open(dest)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--project")
    ap.add_argument("--segment")
    ap.add_argument("--drive", default="qa")
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--street", help="the folder bench_mapping.py --keep wrote (its pack is reused)")
    ap.add_argument("--variants", help="comma-separated names (default: all): " + ", ".join(VARIANTS))
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--budget", metavar="INSIDE[:OUTSIDE]",
                    help="--project only: cleanup + pack made again from the project's build workspace with this "
                         "point budget per 100 m inside the segment's window (and beyond it), into cache/bench_budget; "
                         "give --rtk-stretch-m as the build had it")
    ap.add_argument("--rtk-stretch-m", type=float, default=None, help="the build's KeyframeConfig.min_good_stretch_m")
    args = ap.parse_args()
    base = RelocConfig()
    if args.project:
        from geoloc_studio.mapping.relocalise import project_inputs
        from geoloc_studio.project import Project

        project = Project.load(args.project)
        seg = args.segment or project.model.segments[0].id
        _, pack, frames, fixes, reference, _, _window, offset_s = project_inputs(project, seg, args.drive,
                                                                                 every=args.every)
        base = dataclasses.replace(base, gnss_time_offset_s=offset_s)
        if args.budget:
            pack = rebuilt_pack(project, seg, args.budget, args.rtk_stretch_m)
        segment_m = next(s for s in project.model.segments if s.id == seg)
        segment_m = segment_m.end_m - segment_m.start_m
    else:
        from bench_mapping import street_setup

        from geoloc_studio.mapping.mappack import MapPack

        inputs, _, frames, fixes, reference, _, (_, pack_dir, _) = street_setup(Path(args.street))
        pack = MapPack.open(pack_dir)
        frames = frames[:: args.every]
        segment_m = inputs.end_m - inputs.start_m
    m = pack.manifest
    print(f"pack: {m['counts']['points']} points, {m['bytes']['total'] / 1e6:.3f} MB = "
          f"{m['bytes']['total'] / segment_m * 100 / 1e6:.3f} MB per 100 m of segment ({segment_m:.0f} m), "
          f"{m['bytes_per_100m'] / 1e6:.3f} per 100 m of mapped length; {len(frames)} query frames")
    names = args.variants.split(",") if args.variants else list(VARIANTS)
    out: dict[str, list] = {n: [] for n in names}
    for k in range(args.rounds):
        print(f"round {k + 1}: {load()}", flush=True)
        for n in names if k % 2 == 0 else names[::-1]:
            cfg = dataclasses.replace(base, **VARIANTS[n])
            t0 = time.perf_counter()
            results, s = relocalise_frames(pack, frames, fixes, reference, cfg)
            out[n].append((results, s, time.perf_counter() - t0))
    print(f"end: {load()}\n")
    print(f"{'variant':<20} {'relocalised':>16} {'placed by':>22} {'median':>7} {'p95':>6} {'max':>6} "
          f"{'ms/frame':>8}  ms per stage")
    for n in names:
        runs = out[n]
        s = runs[0][1]
        same = all([r.success for r in x[0]] == [r.success for r in runs[0][0]] for x in runs)
        err = np.array([r.error_m for r in runs[0][0] if r.success and np.isfinite(r.error_m)])
        ms = np.mean([x[1].mean_ms for x in runs])
        steps = {k: np.mean([x[1].ms_by_step[k] for x in runs]) for k in s.ms_by_step}
        how = ", ".join(f"{v} {k}" for k, v in s.placed_by.items())
        print(f"{n:<20} {s.succeeded:>3}/{s.frames} = {s.success_rate:6.1%} {how:>22} {s.median_error_m:7.3f} "
              f"{s.p95_error_m:6.3f} {err.max() if len(err) else np.nan:6.3f} {ms:8.0f}  "
              + " ".join(f"{k} {v:.0f}" for k, v in steps.items())
              + f"; rejected {s.rejected or 'none'}" + ("" if same else "; ROUNDS DIFFER"))
    lost = {n: [f"{r.stamp_s:.2f}" for r in out[n][0][0] if not r.success] for n in names}
    for n, stamps in lost.items():
        print(f"  not relocalised, {n}: {' '.join(stamps) or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
