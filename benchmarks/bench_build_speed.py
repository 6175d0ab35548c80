"""Map build speed: SfM variants against the default, in the same run and load.

    .venv/bin/python benchmarks/bench_build_speed.py [--project DIR] [--segment ID] [--workdir DIR]
        [--seed-workspace DIR] [--variants old,new] [--every 2] [--repeat VARIANT]

Without ``--project`` it renders the test street of ``bench_mapping.py``; with it, the project's
first visual segment (or ``--segment``; e.g. a canyon made by ``bench_canyon.py``; its own cache
is not touched: every variant builds in ``--workdir``). Each variant builds the segment in its
own workspace, one after another; variants with the same keyframe, SIFT and matching settings
share the keyframes, SIFT and matches (made once, by the first; ``--seed-workspace`` takes the first variant's
from a build's workspace, e.g. the project's ``cache/mapping/<segment>--<drive>``), so a mapper
or bundle-adjustment variant costs only its own steps. Prints per variant the uptime load,
every stage's seconds and SfM's steps, the back of SfM (mapping + GNSS-prior BA + final BA),
the time from scratch per 100 m of segment (shared steps counted as they were made), the
build's CPU seconds, the keyframes' RMSE against ground truth, the QA drive relocalised
(every N-th frame), the pack's size and its digest (the sha256 of its manifest's file list).
``--repeat V`` builds variant V a second time (from the shared SIFT and matches) and says
whether every pack file is byte-identical.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from bench_mapping import along_track_error_m, street_setup

from geoloc_studio.errors import GeolocError
from geoloc_studio.mapping.build import BuildConfig, build_map
from geoloc_studio.mapping.cleanup import CleanupConfig
from geoloc_studio.mapping.georef import GeorefConfig
from geoloc_studio.mapping.keyframes import KeyframeConfig
from geoloc_studio.mapping.mappack import MapPack
from geoloc_studio.mapping.relocalise import reference_positions, relocalise_frames
from geoloc_studio.mapping.sfm import SfmConfig
from geoloc_studio.mapping.stages import read_marker

# the mapper and BA settings before session 5 (issue 13, item 4: the back of SfM)
BACK_S4 = {"ba_global_ratio": 1.1, "ba_global_ignore_redundant_points": False, "ba_global_max_iterations": -1,
           "ba_global_max_refinements": 5, "ba_local_max_iterations": -1, "ba_local_max_refinements": 2,
           "prior_max_iterations": 100}
# the mapper settings of sessions 5-7's default (with FAST_MAPPER's, its iteration caps): 2.2-2.6x less mapping CPU,
# but the narrow canyon bent under seeds 1 and 2; since session 8 the default is session 4's mapper ("map-s4")
BACK_S5 = {"ba_global_ratio": 1.5, "ba_global_ignore_redundant_points": True, "ba_global_max_iterations": 20,
           "ba_global_max_refinements": 1, "ba_local_max_iterations": 10, "ba_local_max_refinements": 1}
FAST_MAPPER = {"ba_global_ratio": 1.5, "ba_global_ignore_redundant_points": True, "ba_global_max_refinements": 1,
               "ba_local_max_refinements": 1}
# name -> (keyframe settings, SfM settings[, georef settings[, cleanup settings]]); "old" is the SfM path before issue 13
# item 4, "new" today's default (COLMAP's SIFT per thread in name order, pairs by travel on 2 threads)
VARIANTS = {
    "old": ({}, {"extractor": "colmap", "matcher": "sequential", "num_threads": 1}),
    "new": ({}, {}),
    "new-2000": ({}, {"max_num_features": 2000}),
    "new-1000": ({}, {"max_num_features": 1000}),
    "new-1.0m": ({"spacing_m": 1.0}, {"pair_window_m": 7.5}),
    "new-1.5m": ({"spacing_m": 1.5}, {"pair_window_m": 7.5}),
    "new-win5": ({}, {"pair_window_m": 5.0}),
    "new-mt": ({}, {"deterministic": False}),
    "new-win10": ({}, {"pair_window_m": 10.0}),
    "cv-seq": ({}, {"extractor": "opencv", "matcher": "sequential"}),  # OpenCV SIFT, sequential matching
    "colmap-travel": ({}, {"extractor": "colmap"}),  # COLMAP's one-call SIFT, pairs by travel
    "opencv": ({}, {"extractor": "opencv"}),  # OpenCV's SIFT per thread, in name order
    # COLMAP's SIFT from the image's own resolution (first octave 0) against the doubled image (-1)
    "oct-1": ({}, {"sift_first_octave": -1}),
    "oct0": ({}, {"sift_first_octave": 0}),
    "oct0-1.0m": ({"spacing_m": 1.0}, {"sift_first_octave": 0}),  # frames 0.8 m apart: still every frame
    "oct0-1.5m": ({"spacing_m": 1.5}, {"sift_first_octave": 0}),  # every 2nd frame, still the next 10 paired
    "pairs-5m-6": ({}, {"pair_window_m": 5.0, "min_pair_neighbours": 6}),  # ~0.6x the pairs at 0.8 m
    # first octave 0 with the keyframes 20 m further past each end of the segment (margin_m, the
    # project's 10 m + 20): the points beyond the run's end seen close up, not only from afar
    "oct0-margin30": ({"margin_m": 30.0}, {"sift_first_octave": 0}),
    # the back of SfM (mapper, GNSS-prior BA, final BA), against its settings before session 5's
    # ("back-s4"; "new" is today's: all of map-fast plus the iteration caps); these share the SIFT and matches
    "back-s4": ({}, BACK_S4, {"final_ba_max_iterations": 50}),
    "map-ratio1.5": ({}, BACK_S4 | {"ba_global_ratio": 1.5}, {"final_ba_max_iterations": 50}),  # fewer global BAs
    "map-redundant": ({}, BACK_S4 | {"ba_global_ignore_redundant_points": True}, {"final_ba_max_iterations": 50}),
    "map-refine1": ({}, BACK_S4 | {"ba_global_max_refinements": 1, "ba_local_max_refinements": 1},
                    {"final_ba_max_iterations": 50}),
    "map-fast": ({}, BACK_S4 | FAST_MAPPER, {"final_ba_max_iterations": 50}),  # the three above together
    "ba-caps": ({}, BACK_S4 | {"prior_max_iterations": 30}, {"final_ba_max_iterations": 20}),  # prior BA, final BA
    "fast": ({}, BACK_S4 | FAST_MAPPER | {"prior_max_iterations": 30}, {"final_ba_max_iterations": 20}),
    "fast-caps15": ({}, BACK_S4 | FAST_MAPPER | {"prior_max_iterations": 15}, {"final_ba_max_iterations": 10}),
    "new-lean": ({}, {"ba_local_num_images": 4, "ba_global_ratio": 2.0}),  # local BA over 4 images, global at 2x
    # session 6: first octave 0 with cleanup's range-relative outlier test (the far field kept),
    # and with the mapper and BA settings before session 5 (the 160 m canyon's octave-0 model bent under today's)
    "oct0-depth": ({}, {"sift_first_octave": 0}, {}, {"outlier_test": "depth"}),
    "oct0-back-s4": ({}, {"sift_first_octave": 0} | BACK_S4, {"final_ba_max_iterations": 50}, {"outlier_test": "depth"}),
    "new-depth": ({}, {}, {}, {"outlier_test": "depth"}),
    # octave 0 with today's mapper but without its BA iteration caps (COLMAP's own)
    "oct0-nocaps": ({}, {"sift_first_octave": 0, "ba_global_max_iterations": -1, "ba_local_max_iterations": -1}, {},
                    {"outlier_test": "depth"}),
    # session 7: octave 0 with the mapper's iteration caps forced on (the default lifts them below
    # SfmConfig.ba_caps_min_keypoints, i.e. at octave 0: then oct0-depth = oct0-nocaps)
    "oct0-capped": ({}, {"sift_first_octave": 0, "ba_caps_min_keypoints": 0}, {}, {"outlier_test": "depth"}),
    # session 8: octave 0 with more keypoints from more scales per octave and lower thresholds
    # (a canyon's keyframes: 594 -> 806 / 1018 per keyframe, SIFT 0.36x / 0.45x octave -1's),
    # the mapper uncapped (its caps rule counts keypoints: r6's ~1000 would be capped)
    "oct0-r4": ({}, {"sift_first_octave": 0, "sift_octave_resolution": 4, "sift_peak_threshold": 0.002,
                     "sift_edge_threshold": 20.0, "ba_caps_min_keypoints": 2000}, {}, {"outlier_test": "depth"}),
    "oct0-r6": ({}, {"sift_first_octave": 0, "sift_octave_resolution": 6, "sift_peak_threshold": 0.001,
                     "sift_edge_threshold": 20.0, "ba_caps_min_keypoints": 2000}, {}, {"outlier_test": "depth"}),
}
VARIANTS["oct0-depth-p6"] = ({}, {"sift_first_octave": 0, "pair_window_m": 4.5, "min_pair_neighbours": 6}, {},
                             {"outlier_test": "depth"})  # octave 0 with 0.6x the pairs (seg-002's matching)
R6 = VARIANTS["oct0-r6"]
VARIANTS |= {  # oct0-r6 with other RANSAC and mapper seeds: is its straight narrow canyon luck?
    f"oct0-r6-seed{k}": (R6[0], R6[1] | {"seed": k}, *R6[2:]) for k in (1, 2)}
VARIANTS |= {f"new-seed{k}": ({}, {"seed": k}) for k in (1, 2)}  # the default under other seeds
# sessions 5-7's default (the "new-seed2-*" below are it with one change), under seeds 0, 1, 2
VARIANTS |= {"back-s5": ({}, BACK_S5)} | {f"back-s5-seed{k}": ({}, BACK_S5 | {"seed": k}) for k in (1, 2)}
# ... and its GNSS-prior BA run to session 4's 100 iterations (not 15): does it straighten a bent model?
VARIANTS["new-seed2-prior100"] = ({}, BACK_S5 | {"seed": 2, "prior_max_iterations": 100})
VARIANTS["new-seed2-nocaps"] = ({}, BACK_S5 | {"seed": 2, "ba_caps_min_keypoints": 10**6})  # the mapper's BAs uncapped
VARIANTS |= {f"new-seed{k}-back-s4": ({}, BACK_S4 | {"seed": k}, {"final_ba_max_iterations": 50})  # session 4's back end
             for k in (1, 2)}
VARIANTS |= {  # which of session 5's mapper settings bends it: each one back to session 4's
    "new-seed2-ratio1.1": ({}, BACK_S5 | {"seed": 2, "ba_global_ratio": 1.1}),
    "new-seed1-ratio1.1": ({}, BACK_S5 | {"seed": 1, "ba_global_ratio": 1.1}),
    "new-ratio1.1": ({}, BACK_S5 | {"ba_global_ratio": 1.1}),
    "oct0-depth-ratio1.1": ({}, {"sift_first_octave": 0, "ba_global_ratio": 1.1}, {}, {"outlier_test": "depth"}),
    "oct0-depth-p6-ratio1.1": ({}, VARIANTS["oct0-depth-p6"][1] | {"ba_global_ratio": 1.1}, {}, {"outlier_test": "depth"}),
    "new-seed2-redundant": ({}, BACK_S5 | {"seed": 2, "ba_global_ignore_redundant_points": False}),
    "new-seed2-refine": ({}, BACK_S5 | {"seed": 2, "ba_global_max_refinements": 5, "ba_local_max_refinements": 2}),
}
VARIANTS["oct0-r6-prior100"] = (R6[0], R6[1] | {"prior_max_iterations": 100}, *R6[2:])
# session 8 (seed-robust default): session 4's mapper with the GNSS-prior and final BA caps
# ("map-s4": ratio 1.1, redundant points kept, mapper uncapped, 5/2 refinements; the default since),
# and only the two levers that each straightened seed 2 ("map-r11-ref": ratio 1.1 + 5/2 refinements,
# session 5's caps and redundant points skipped), under seeds 0, 1, 2
MAPPER_S4 = {k: v for k, v in BACK_S4.items() if k != "prior_max_iterations"}
R11_REF = BACK_S5 | {"ba_global_ratio": 1.1, "ba_global_max_refinements": 5, "ba_local_max_refinements": 2}
for _name, _sfm in (("map-s4", MAPPER_S4), ("map-r11-ref", R11_REF)):
    VARIANTS[_name] = ({}, _sfm)
    VARIANTS |= {f"{_name}-seed{k}": ({}, _sfm | {"seed": k}) for k in (1, 2)}
VARIANTS |= {f"back-s4-seed{k}": VARIANTS[f"new-seed{k}-back-s4"] for k in (1, 2)}
# session 9: the default until session 9 (keyframes every 0.75 m = every frame, COLMAP's registration floor of 30
# PnP inliers), and keyframes every 1.5 m (every 2nd frame of drives 0.8 m apart) on session 8's mapper (map-s4):
# with the floor of 30 (session 8's new-1.5m) the narrow canyon's model broke in two where a keyframe had 20-25 inliers;
# with 20 (the default since), under seeds 0, 1, 2
VARIANTS["s8"] = ({"spacing_m": 0.75}, {"abs_pose_min_num_inliers": 30})
VARIANTS["s1.5-reg30"] = ({"spacing_m": 1.5}, {"abs_pose_min_num_inliers": 30})
VARIANTS |= {"s1.5-reg20": ({"spacing_m": 1.5}, {"abs_pose_min_num_inliers": 20})} | {
    f"s1.5-reg20-seed{k}": ({"spacing_m": 1.5}, {"abs_pose_min_num_inliers": 20, "seed": k}) for k in (1, 2)}
# ... and each keyframe paired with its next 5 (not 10): the same 7.5 m of travel as today's 10 at 0.75 m
S15_N5 = {"abs_pose_min_num_inliers": 20, "min_pair_neighbours": 5}
VARIANTS |= {"s1.5-reg20-n5": ({"spacing_m": 1.5}, S15_N5)} | {
    f"s1.5-reg20-n5-seed{k}": ({"spacing_m": 1.5}, S15_N5 | {"seed": k}) for k in (1, 2)}
# ... and the default with OpenCV's SIFT (session 4's "opencv" drifted on the canyon, before the GNSS-prior BA, the
# refined georeferencing and the seed-robust mapper); at first octave -1 it runs on the image as it is (OpenCV's SIFT
# always doubles it), i.e. the same octaves as COLMAP's, so no other setting goes with it; under seeds 0, 1, 2.
# seg-002 1.34x faster, but c200n's model broke in 3 at seed 0: not the default (docs/mapping.md, session 9)
CV = {"abs_pose_min_num_inliers": 20, "extractor": "opencv"}
VARIANTS |= {"s1.5-reg20-cv": ({"spacing_m": 1.5}, CV)} | {
    f"s1.5-reg20-cv-seed{k}": ({"spacing_m": 1.5}, CV | {"seed": k}) for k in (1, 2)}
# ... and with the registration floor at 15 inliers (not 20): does OpenCV's SIFT then keep c200n in one piece?
CV15 = CV | {"abs_pose_min_num_inliers": 15}
VARIANTS |= {"s1.5-reg15-cv": ({"spacing_m": 1.5}, CV15)} | {
    f"s1.5-reg15-cv-seed{k}": ({"spacing_m": 1.5}, CV15 | {"seed": k}) for k in (1, 2)}
# session 10: the mapping on both cores: COLMAP's hierarchical pipeline cuts the keyframes into clusters of at most N
# (+ 20 shared with the neighbour), maps them 2 at a time on one thread each and merges them ("splitN"); each keyframe
# always paired with its next 8 / 7 (not 10: session 9's 5 lost accuracy on seg-002), alone and with the split
VARIANTS |= {f"split{n}": ({}, {"map_split_max_keyframes": n}) for n in (60, 90)}
VARIANTS |= {f"n{k}": ({}, {"min_pair_neighbours": k}) for k in (7, 8)}
VARIANTS |= {f"n{k}-split{n}": ({}, {"min_pair_neighbours": k, "map_split_max_keyframes": n}) for k in (7, 8) for n in (60, 90)}
VARIANTS["split90-prior100"] = ({}, {"map_split_max_keyframes": 90, "prior_max_iterations": 100})  # the merge's bend out?
for _name in ("split90", "n8", "n8-split90", "n7-split90"):
    VARIANTS |= {f"{_name}-seed{k}": (VARIANTS[_name][0], VARIANTS[_name][1] | {"seed": k}) for k in (1, 2)}
# ... and the default with the georef stage's DSM walls and odometry read in that stage, after the mapping (as before
# session 10; the default reads them on a thread while SfM maps): build_map's options, not settings (the same pack)
VARIANTS["serial"] = ({}, {})
BUILD_OPTIONS = {"serial": {"read_ahead": False}}
# what SfM's extraction and matching depend on: variants that differ only in other settings share them
FRONT_SETTINGS = ("max_num_features", "extractor", "sift_first_octave", "sift_octave_resolution", "sift_peak_threshold",
                  "sift_edge_threshold", "matcher", "pair_window_m", "min_pair_neighbours",
                  "match_ratio", "overlap", "quadratic_overlap", "seed", "deterministic", "num_threads")
# ... and what the extraction alone depends on: a variant with other pairs still takes the keyframes and SIFT made
# by an earlier one (its matching is made again: the step keys decide)
SIFT_SETTINGS = ("max_num_features", "extractor", "sift_first_octave", "sift_octave_resolution", "sift_peak_threshold",
                 "sift_edge_threshold", "deterministic")
MADE: set[Path] = set()  # the shared fronts this run has written from a build's own workspace
SHARED_FILES = ("keyframes", "keyframes.json", "keyframes.done.json", "sfm_extract.done.json",
                "sfm_match.done.json", "sfm/database.db", "sfm/matching.key", "sfm/pairs.txt")


def setup(args, tmp: Path):
    """(inputs, truth, QA frames, QA fixes, QA truth, antenna lever arm)."""
    if not args.project:
        inputs, truth, qa_frames, qa_fixes, qa_truth, _n, _places = street_setup(tmp)
        return inputs, truth, qa_frames, qa_fixes, qa_truth, 0.0
    from geoloc_studio.mapping.jobs import build_inputs
    from geoloc_studio.mapping.relocalise import drive_frames_in_window
    from geoloc_studio.mapping.source import read_drive, read_reference
    from geoloc_studio.project import Project

    project = Project.load(args.project)
    seg = next(s for s in project.model.segments if s.mode == "visual" and args.segment in (None, s.id))
    inputs = build_inputs(project, seg.id, "mapping")
    frames, fixes, camera = inputs.load_drive()
    inputs.load_drive = lambda: (frames, fixes, camera)
    truth = read_reference(project.resolve(project.model.drive("mapping").path).with_suffix(".gt.csv"))
    qpath = project.resolve(project.model.drive("qa").path)
    qa_frames, qa_fixes, _ = read_drive(qpath, project.model.crs, None, inputs.source_drive.get("geoid_height_m"))
    qa_frames = drive_frames_in_window(qa_frames, qa_fixes, inputs.route_xy_m, inputs.route_chainage_m, inputs.window_m)
    return (inputs, truth, qa_frames, qa_fixes, read_reference(qpath.with_suffix(".gt.csv")),
            project.model.mapping.antenna_above_camera_m)


def load() -> str:
    return " ".join(f"{v:.1f}" for v in os.getloadavg())


def cpu_s() -> float:
    """CPU seconds (user + system) of this process's threads and of its finished children (SIFT
    and matching run in worker processes): at a load of 5-10 on 2 cores the same single-threaded
    mapping took 23 s or 106 s of wall time, its CPU time does not vary so."""
    import resource

    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                  resource.getrusage(resource.RUSAGE_CHILDREN)))


def pack_digest(pack_dir: Path) -> str:
    files = MapPack.open(pack_dir).manifest["files"]
    return hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()[:16]


def run_variant(name: str, inputs, lever: float, tmp: Path, tag: str = "") -> tuple:
    kf_over, sfm_over, *rest = VARIANTS[name]
    georef_over = rest[0] if rest else {}
    cleanup_over = rest[1] if len(rest) > 1 else {}
    if "margin_m" in kf_over:  # the build's window only: the QA frames stay those of the segment's
        inputs = dataclasses.replace(inputs, margin_m=kf_over["margin_m"])
    config = BuildConfig(keyframes=KeyframeConfig(**{k: v for k, v in kf_over.items() if k != "margin_m"}),
                         sfm=SfmConfig(**sfm_over),
                         georef=GeorefConfig(antenna_above_camera_m=lever, **georef_over),
                         cleanup=CleanupConfig(**cleanup_over))
    ws, pack = tmp / f"ws-{name}{tag}", tmp / f"pack-{name}{tag}"
    shutil.rmtree(ws, ignore_errors=True)
    shutil.rmtree(pack, ignore_errors=True)
    front = {k: v for k, v in sfm_over.items() if k in FRONT_SETTINGS}
    # the same keyframes and matches: made once, by the first variant that needs them (--repeat
    # too: it checks what the variant's own settings make); their markers' keys decide reuse
    shared = tmp / f"front-{json.dumps([kf_over, front], sort_keys=True)}"
    sift = {k: v for k, v in sfm_over.items() if k in SIFT_SETTINGS}
    sift_shared = next((f for f in sorted(tmp.glob("front-*")) if json.loads(f.name[6:])[0] == kf_over
                        and {k: v for k, v in json.loads(f.name[6:])[1].items() if k in SIFT_SETTINGS} == sift), None)
    if shared.exists():
        shutil.copytree(shared, ws)
    elif sift_shared is not None:
        shutil.copytree(sift_shared, ws)
    before, cpu0 = load(), cpu_s()
    result = build_map(inputs, ws, pack, config, **BUILD_OPTIONS.get(name, {}))
    result.cpu_s = cpu_s() - cpu0
    if shared not in MADE:  # made here, or a --seed-workspace whose steps this build had to make again
        MADE.add(shared)
        shutil.rmtree(shared, ignore_errors=True)
        for f in SHARED_FILES:
            src, dst = ws / f, shared / f
            dst.parent.mkdir(parents=True, exist_ok=True)
            if src.is_dir():
                shutil.copytree(src, dst)
            elif src.exists():
                shutil.copy2(src, dst)
    return result, ws, pack, f"{before} -> {load()}"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--project", help="a project (its first visual segment; drives 'mapping' and 'qa' with .gt.csv)")
    ap.add_argument("--segment", help="the project's segment (default: its first visual one)")
    ap.add_argument("--seed-workspace", metavar="DIR",
                    help="start the first variant's keyframes, SIFT and matches from this build workspace (e.g. the "
                         "project's cache for the default; their markers' keys decide reuse)")
    ap.add_argument("--workdir", default="/tmp/bench-build-speed")
    ap.add_argument("--variants", default="old,new", help=f"comma-separated, of: {', '.join(VARIANTS)}")
    ap.add_argument("--every", type=int, default=2, help="QA frames: every N-th (default 2; 1: every frame)")
    ap.add_argument("--repeat", metavar="VARIANT",
                    help="build this variant again (from the shared keyframes, SIFT and matches); compare the packs")
    args = ap.parse_args()
    tmp = Path(args.workdir)
    tmp.mkdir(parents=True, exist_ok=True)
    for old in tmp.glob("front-*"):
        shutil.rmtree(old)
    if args.seed_workspace:  # an earlier build's keyframes, SIFT and matches (their keys decide reuse)
        kf_first, sfm_first = VARIANTS[args.variants.split(",")[0]][:2]
        front_first = {k: v for k, v in sfm_first.items() if k in FRONT_SETTINGS}
        seed = tmp / f"front-{json.dumps([kf_first, front_first], sort_keys=True)}"
        for f in SHARED_FILES:
            src, dst = Path(args.seed_workspace) / f, seed / f
            dst.parent.mkdir(parents=True, exist_ok=True)
            if src.is_dir():
                shutil.copytree(src, dst)
            elif src.exists():
                shutil.copy2(src, dst)
    inputs, truth, qa_frames, qa_fixes, qa_truth, lever = setup(args, tmp)
    seg_m = inputs.end_m - inputs.start_m
    print(f"segment {inputs.segment_id} {inputs.start_m:.0f}-{inputs.end_m:.0f} m ({seg_m:.0f} m); "
          f"{len(qa_frames[::args.every])} QA frames (every {args.every}); {os.cpu_count()} cores")
    rows = []
    for name in args.variants.split(","):
        try:
            result, ws, pack, loads = run_variant(name, inputs, lever, tmp)
        except GeolocError as exc:  # e.g. a spacing too wide to hold the model together
            print(f"\n{name}: failed: {exc}")
            continue
        kf = MapPack.open(pack).keyframes()
        err = np.linalg.norm(kf["centres_m"] - reference_positions(kf["stamps_s"], truth), axis=1)
        along = along_track_error_m(kf["stamps_s"], kf["centres_m"], truth)
        _, q = relocalise_frames(MapPack.open(pack), qa_frames[::args.every], qa_fixes, qa_truth)
        m = MapPack.open(pack).manifest
        sfm = result.info.get("sfm", {})
        # a step shared with an earlier variant counts with the time it took there: from scratch
        reused = sum(result.sfm_steps_s.get(k, 0.0) for k in sfm.get("reused_steps", []))
        total = sum(result.made_s.values()) + reused
        final_ba = ((result.info.get("georef") or {}).get("refined") or {}).get("final_bundle_adjustment") or {}
        back = {k: result.sfm_steps_s.get(k, float("nan")) for k in ("sfm_map", "sfm_priors")}
        back["final_ba"] = final_ba.get("elapsed_s", float("nan"))
        rows.append((name, total))
        print(f"\n{name}: load {loads}; {result.keyframes} keyframes, {sfm.get('registered')} registered, "
              f"{sfm.get('points')} SfM points")
        print(f"  stages: {result.describe_stages()}")
        ext, mat = (read_marker(ws, s) or {} for s in ("sfm_extract", "sfm_match"))
        print(f"  SIFT keypoints per keyframe {ext.get('info', {}).get('features')}; pairs {mat.get('info')}")
        print(f"  back of SfM: mapping {back['sfm_map']:.1f} s + GNSS priors BA {back['sfm_priors']:.1f} s + final BA "
              f"{back['final_ba']:.1f} s = {sum(back.values()):.1f} s; from scratch {total:.1f} s = "
              f"{total / seg_m * 100:.0f} s per 100 m of segment; this build's CPU {result.cpu_s:.1f} s")
        print(f"  keyframes vs truth: RMSE {np.sqrt(np.nanmean(err ** 2)):.3f} m, along RMS "
              f"{np.sqrt(np.nanmean(along ** 2)):.3f} m; QA {q.succeeded}/{q.frames} = {q.success_rate:.1%}, median "
              f"{q.median_error_m:.3f} m, p95 {q.p95_error_m:.3f} m; pack {m['counts']['points']} points, "
              f"{m['bytes_per_100m_segment'] / 1e6:.3f} MB per 100 m of segment "
              f"({m['bytes_per_100m'] / 1e6:.3f} per 100 m mapped); digest {pack_digest(pack)}")
    base = dict(rows).get("old")
    if base:
        print("\nbuild time against 'old' (same run): "
              + ", ".join(f"{n} {t:.0f} s = {base / t:.2f}x" for n, t in rows if n != "old"))
    if args.repeat:
        _r, _ws, pack2, loads = run_variant(args.repeat, inputs, lever, tmp, tag="-again")
        a = MapPack.open(tmp / f"pack-{args.repeat}").manifest["files"]
        b = MapPack.open(pack2).manifest["files"]
        differ = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
        print(f"\n{args.repeat} built again (load {loads}): "
              + ("every pack file byte-identical" if not differ else f"pack files differ: {differ}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
