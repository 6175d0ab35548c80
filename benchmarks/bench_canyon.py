"""Along-track accuracy in a long uniform canyon with GNSS only at the ends: the georeferencing
levers measured one against another on the same SfM model, then the QA drive relocalised.

    .venv/bin/python benchmarks/bench_canyon.py [--project DIR] [--length-m 160] [--bearing-deg 62] [--every 2]
        [--pose-priors on|off|robust] [--rtk-stretch-m 15] [--copy-with-odometry SRC]

Without ``--project`` it renders ``tests/mapping_fixtures.Canyon`` (continuous facades both
sides, RTK only in the open squares at the ends, 4 m-sigma float fixes with a wandering
multipath bias inside, the QA drive in the other lane, both with 50 Hz wheel odometry) into
``--workdir``; an existing project folder made so is reused, as is its build workspace (stages
already done are skipped). ``--copy-with-odometry SRC`` copies a canyon project rendered before
odometry existed (its route, rasters, project file and drives, not its cache) to ``--project``,
each drive rewritten message for message with ``/odom`` added from its ground truth by the same
generator (``geoloc_samples.odometry``), so the lever is measured without rendering again.
Prints per lever: keyframe RMSE vs ground truth, along-track RMSE / max, across RMSE, the
claimed 1-sigma along (median / max) and how many keyframes lie within 2 sigma, the odometry
scale error estimated (and the true one, from the odometry against the ground truth), and the
along-track error per 20 m of chainage; then the default pack's size per 100 m of segment and of
mapped length, and the QA relocalisation against a pack of each lever in ``--qa-levers``.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from geoloc_studio.mapping.build import BuildConfig, build_map
from geoloc_studio.mapping.georef import GeorefConfig, run_georef
from geoloc_studio.mapping.keyframes import KeyframeConfig
from geoloc_studio.mapping.relocalise import reference_positions
from geoloc_studio.mapping.sfm import SfmConfig

NO_ODO = {"use_odometry": False}
NO_BA = {"final_bundle_adjustment": False}  # every lever but the default: the refinement's points as carried
LEVERS = {
    "similarity alone": {"route_lateral_sigma_m": 0.0, "ground_sigma_m": 0.0, "wall_shift_sigma_m": 0.0, **NO_ODO},
    "+ lane and ground": {"wall_shift_sigma_m": 0.0, **NO_ODO},
    "+ DSM walls": NO_ODO,
    "+ wheel odometry": {},
    "+ final bundle adjustment (default)": {"final_bundle_adjustment": True},
    "+ float fixes by covariance": {"refine_with_float_fixes": True, **NO_ODO},
    "+ odometry + float fixes": {"refine_with_float_fixes": True},
    "lane/ground + float fixes": {"wall_shift_sigma_m": 0.0, "refine_with_float_fixes": True, **NO_ODO},
    "odometry alone (no lane/ground/walls)": {"route_lateral_sigma_m": 0.0, "ground_sigma_m": 0.0,
                                              "wall_shift_sigma_m": 0.0},
}


def copy_with_odometry(src: Path, dest: Path) -> None:
    """``src``'s canyon project (no cache, maps or QA runs) at ``dest``, every drive with ``/odom``."""
    from geoloc_samples.odometry import add_odometry_to_mcap
    from geoloc_studio.mapping.source import read_reference
    from mapping_fixtures import CANYON_ODOMETRY_SEEDS

    dest.mkdir(parents=True)
    for item in src.iterdir():
        if item.is_file():
            shutil.copy(item, dest / item.name)
        elif item.name == "tle":
            shutil.copytree(item, dest / item.name)
    (dest / "drives").mkdir()
    for mcap in sorted((src / "drives").glob("*.mcap")):
        gt = mcap.with_suffix(".gt.csv")
        shutil.copy(gt, dest / "drives" / gt.name)
        odo = add_odometry_to_mcap(mcap, dest / "drives" / mcap.name, read_reference(gt),
                                   CANYON_ODOMETRY_SEEDS[mcap.stem])
        print(f"{mcap.name}: copied with /odom ({len(odo['t_s'])} messages, true scale error "
              f"{100 * float(odo['scale_error']):+.2f} %)")


def true_scale_error(project, drive: str, stamps_s: np.ndarray, truth: np.ndarray) -> float:
    """The odometry's real scale error over the keyframes' span: its distance over the truth's."""
    from geoloc_studio.mapping.source import read_odometry

    d = project.model.drive(drive)
    track = read_odometry(project.resolve(d.path), d.topics or None)
    if track is None:
        return float("nan")
    t = np.sort(stamps_s)
    travel = track.at(t[[0, -1]])[0]
    ref = reference_positions(np.linspace(t[0], t[-1], 2000), truth)
    true_m = float(np.linalg.norm(np.diff(ref[:, :2], axis=0), axis=1).sum())
    return float((travel[1] - travel[0]) / true_m - 1.0)


def facade_offsets(points_m: np.ndarray, length_m: float, bearing_deg: float) -> str:
    """Median distance of the pack's facade points (over 3 m up, within 3 m of a facade) from the
    canyon's true facade planes (+ = outside the street, i.e. the street too wide), per 20 m."""
    from mapping_fixtures import ORIGIN_M, Canyon

    c = Canyon(length_m=length_m, bearing_deg=bearing_deg)
    loc = (points_m[:, :2] - ORIGIN_M[:2]) @ c.rotation
    z = points_m[:, 2] - ORIGIN_M[2]
    half = 8.0  # Canyon's default half_width_m (the benchmark builds it so)
    fac = (z > 3) & (np.abs(np.abs(loc[:, 1]) - half) < 3) & (loc[:, 0] > 30) & (loc[:, 0] < c.length_m - 30)
    err = np.abs(loc[fac, 1]) - half
    bins = np.floor(loc[fac, 0] / 20) * 20
    return " ".join(f"{b:.0f}:{np.median(err[bins == b]):+.2f}" for b in np.unique(bins)) + (
        f"; all {np.median(err):+.2f}, |.| p90 {np.percentile(np.abs(err), 90):.2f} ({fac.sum()} points)")


def errors_along_across(stamps_s, centres_m, truth):
    """Per keyframe: error along the direction of travel, across it, 3-D norm."""
    ref = reference_positions(stamps_s, truth)
    order = np.argsort(stamps_s)
    t = np.gradient(ref[order, :2], axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    d = (centres_m - ref)[order]
    along = (d[:, :2] * t).sum(1)
    across = d[:, 0] * t[:, 1] - d[:, 1] * t[:, 0]
    return along, across, np.linalg.norm(d, axis=1), order


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--project", help="a canyon project made by tests/mapping_fixtures.write_canyon_project")
    ap.add_argument("--workdir", default="/tmp/bench-canyon")
    ap.add_argument("--length-m", type=float, default=160.0)
    ap.add_argument("--bearing-deg", type=float, default=62.0)
    ap.add_argument("--copy-with-odometry", metavar="SRC", help="a canyon project without odometry to copy to "
                    "--project with /odom added to its drives (not rendered again)")
    ap.add_argument("--qa-levers", nargs="*", default=["+ DSM walls", "+ wheel odometry",
                                                       "+ final bundle adjustment (default)"],
                    help="levers whose own pack the QA drive is relocalised against")
    ap.add_argument("--no-qa", action="store_true", help="the levers only (no relocalisation)")
    ap.add_argument("--every", type=int, default=2, help="QA frames: every N-th (default 2)")
    ap.add_argument("--pose-priors", choices=("on", "off", "robust"), default="on",
                    help="SfM's last bundle adjustment with the GNSS fixes as position priors (default on)")
    ap.add_argument("--rtk-stretch-m", type=float, default=KeyframeConfig().min_good_stretch_m,
                    help="the keyframe window's ends move out until they hold this much RTK (default 15; 30 takes "
                         "the keyframes on into the squares)")
    args = ap.parse_args()

    from geoloc_studio.mapping.jobs import build_inputs, pack_path_for, workspace_for
    from geoloc_studio.mapping.mappack import MapPack
    from geoloc_studio.mapping.relocalise import relocalise_project
    from geoloc_studio.mapping.source import read_reference
    from geoloc_studio.project import Project

    root = Path(args.project) if args.project else Path(args.workdir) / "canyon"
    if args.copy_with_odometry and not (root / "project.toml").exists():
        copy_with_odometry(Path(args.copy_with_odometry), root)
    if not (root / "project.toml").exists():
        from mapping_fixtures import Canyon, write_canyon_project

        t0 = time.perf_counter()
        write_canyon_project(root, Canyon(length_m=args.length_m, bearing_deg=args.bearing_deg))
        print(f"rendered the canyon project in {time.perf_counter() - t0:.0f} s: {root}")
    project = Project.load(root)
    seg = project.model.segments[0]
    truth = read_reference(root / "drives" / "mapping.gt.csv")
    inputs = build_inputs(project, seg.id, "mapping")
    ws, pack = workspace_for(project, seg.id, "mapping"), pack_path_for(project, seg.id)
    t0 = time.perf_counter()
    sfm = SfmConfig(pose_priors=args.pose_priors != "off", prior_robust_loss=args.pose_priors == "robust")
    kf = KeyframeConfig(min_good_stretch_m=args.rtk_stretch_m)
    result = build_map(inputs, ws, pack, BuildConfig(keyframes=kf, sfm=sfm), progress=None)
    build_s = time.perf_counter() - t0
    seg_len = seg.end_m - seg.start_m
    print(f"segment {seg.id} {seg.start_m:.0f}-{seg.end_m:.0f} m ({seg_len:.0f} m), {result.keyframes} keyframes; "
          f"build {build_s:.1f} s this run (reused: {result.skipped or 'none'})")
    for stage, s in result.made_s.items():
        print(f"  {stage:<10} {s:8.1f} s  ({s / seg_len * 100:.1f} s per 100 m of segment)")
    print(f"  total      {sum(result.made_s.values()):8.1f} s  "
          f"({sum(result.made_s.values()) / seg_len * 100:.1f} s per 100 m of segment)")

    print(f"SfM GNSS position priors: {args.pose_priors} {result.info.get('sfm', {}).get('pose_priors', '')}")
    print("\ngeoreferencing levers (same SfM model; keyframe centres vs ground truth):")
    print(f"  {'lever':<38} {'rmse_m':>7} {'along_rms':>9} {'along_max':>9} {'across_rms':>10} "
          f"{'sig_along_med':>13} {'sig_along_max':>13} {'within_2sig':>11} {'odo_scale_err':>13}")
    walls = inputs.load_walls() if inputs.load_walls else None
    odometry = inputs.load_odometry() if inputs.load_odometry else None
    scratch = ws.parent / f"{ws.name}.levers"
    qa_packs = {}
    true_scale = float("nan")
    for name, over in LEVERS.items():
        shutil.rmtree(scratch, ignore_errors=True)
        (scratch / "sfm").mkdir(parents=True)
        shutil.copy(ws / "keyframes.json", scratch / "keyframes.json")
        shutil.copy(ws / "sfm" / "export.npz", scratch / "sfm" / "export.npz")
        shutil.copy(ws / "sfm.done.json", scratch / "sfm.done.json")  # says whether SfM had the GNSS priors
        for model in ("model", "model_priors"):  # the final bundle adjustment starts from the SfM model
            if (ws / "sfm" / model).is_dir():
                shutil.copytree(ws / "sfm" / model, scratch / "sfm" / model)
        cfg = dataclasses.replace(GeorefConfig(), **{**NO_BA, **over})
        t_lever = time.perf_counter()
        summary = run_georef(scratch, "lever", cfg, name, inputs.route_xy_m, inputs.route_chainage_m, inputs.ground_m,
                             walls if cfg.wall_shift_sigma_m > 0 else None, odometry)
        lever_s = time.perf_counter() - t_lever
        with np.load(scratch / "georef" / "model.npz") as z:
            along, across, err, order = errors_along_across(z["stamps_s"], z["centres_m"], truth)
            sig = z["sigma_along_m"][order]
            chain = z["chainage_m"][order]
            backing = z["along_backed_by"][order]
            stamps = z["stamps_s"]
        if not np.isfinite(true_scale):
            true_scale = true_scale_error(project, "mapping", stamps, truth)
        within = np.abs(along) <= 2 * sig
        odo = (summary.get("refined") or {}).get("odometry")
        est = (f"{100 * odo['scale_error']:+.2f}+-{100 * odo['scale_error_sigma']:.2f}%" if odo else "-")
        print(f"  {name:<38} {np.sqrt(np.mean(err ** 2)):7.3f} {np.sqrt(np.mean(along ** 2)):9.3f} "
              f"{np.abs(along).max():9.3f} {np.sqrt(np.mean(across ** 2)):10.3f} {np.median(sig):13.3f} "
              f"{sig.max():13.3f} {within.mean():11.0%} {est:>13}")
        bins = np.floor(chain / 20.0) * 20.0
        print("      along per 20 m: " + " ".join(f"{b:.0f}:{np.mean(along[bins == b]):+.2f}" for b in np.unique(bins)))
        fba = (summary.get("refined") or {}).get("final_bundle_adjustment")
        print(f"      georef {lever_s:.1f} s" + (f" (final bundle adjustment {fba['elapsed_s']:.1f} s: keyframes moved "
                                                 f"median {fba['keyframe_shift_median_m']:.3f} m, points median "
                                                 f"{fba['point_shift_median_m']:.3f} m, p95 {fba['point_shift_p95_m']:.3f} m; "
                                                 f"median reprojection (carried points) "
                                                 f"{fba['reprojection_error_px_before']:.2f} -> "
                                                 f"{fba['reprojection_error_px_after']:.2f} px)"
                                                 if fba and fba.get("applied") else ""))
        print("      backed by: " + ", ".join(f"{b} {int((backing == b).sum())} kf (within 2 sigma "
                                              f"{within[backing == b].mean():.0%})" for b in np.unique(backing)))
        if name in args.qa_levers and not args.no_qa:
            from geoloc_studio.mapping.cleanup import run_cleanup
            from geoloc_studio.mapping.mappack import run_mappack

            lever_pack = ws.parent / f"{ws.name}.pack-{len(qa_packs)}"
            run_cleanup(scratch, "lever", inputs.route_xy_m, inputs.route_chainage_m, inputs.window_m)
            run_mappack(scratch, "lever", lever_pack, {"id": seg.id, "start_m": seg.start_m, "end_m": seg.end_m,
                                                       "margin_m": inputs.margin_m}, inputs.crs,
                        MapPack.open(pack).camera, inputs.source_drive, {})
            qa_packs[name] = lever_pack
            print("      facade points off the true facades (median per 20 m of local x, m): "
                  + facade_offsets(MapPack.open(lever_pack).load().points_m, args.length_m, args.bearing_deg))
    shutil.rmtree(scratch, ignore_errors=True)
    print(f"  true odometry scale error (odometry distance / ground truth - 1 over the keyframes): "
          f"{100 * true_scale:+.2f} %")

    m = MapPack.open(pack).manifest
    print(f"\npack: {m['counts']['points']} points, {m['bytes']['total'] / 1e6:.3f} MB = "
          f"{m['bytes_per_100m_segment'] / 1e6:.3f} MB per 100 m of segment, "
          f"{m['bytes_per_100m'] / 1e6:.3f} MB per 100 m of mapped length ({m['mapped_length_m']:.0f} m)")
    u = m["georef"]["uncertainty"]
    print(f"uncertainty: {u['method']}; along median {u['sigma_along_m']['median']:.3f} m, max "
          f"{u['sigma_along_m']['max']:.3f} m; along-track from SfM alone: {u['along_sfm_only_m'] or 'nowhere'}")
    print(f"gnss time offset: {m['georef']['gnss_time_offset']}")
    for line in MapPack.open(pack).info.describe_uncertainty():
        print(f"  {line}")
    if args.no_qa:
        return 0
    t0 = time.perf_counter()
    run = relocalise_project(project, seg.id, "qa", every=args.every, save=False)
    s = run["summary"]
    print(f"relocalisation (QA drive, other lane, every {args.every}): {s['succeeded']}/{s['frames']} = "
          f"{s['success_rate']:.1%}, median {s['median_error_m']:.3f} m, p95 {s['p95_error_m']:.3f} m, "
          f"{s['mean_ms']:.0f} ms per frame ({time.perf_counter() - t0:.0f} s); rejected poses {s['rejected'] or 'none'}; "
          f"ms per step: " + ", ".join(f"{k} {v:.0f}" for k, v in s["ms_by_step"].items()))
    if qa_packs:
        from geoloc_studio.mapping.relocalise import drive_frames_in_window, relocalise_frames

        qa_in = build_inputs(project, seg.id, "qa")
        frames, fixes, _camera = qa_in.load_drive()
        chosen = drive_frames_in_window(frames, fixes, qa_in.route_xy_m, qa_in.route_chainage_m,
                                        qa_in.window_m)[::max(args.every, 1)]
        qa_truth = read_reference(root / "drives" / "qa.gt.csv")
        for name, lever_pack in qa_packs.items():
            _res, s = relocalise_frames(MapPack.open(lever_pack), chosen, fixes, qa_truth)
            s = s.to_dict()
            print(f"  QA against the pack of '{name}': {s['succeeded']}/{s['frames']}, median "
                  f"{s['median_error_m']:.3f} m, p95 {s['p95_error_m']:.3f} m")
            shutil.rmtree(lever_pack, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
