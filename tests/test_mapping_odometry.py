"""Wheel odometry as a lever along a canyon (issue 13, items 2 and 3): the distance travelled
between keyframes is an observation of the refinement along the route, the odometry's scale error
an unknown of it, and the uncertainty says what backs the along-track position where GNSS does not."""

from __future__ import annotations

import numpy as np
import pytest

from geoloc_studio.mapping.georef import GeorefConfig, along_backing, keyframe_along_scatter, refine_along_route


def _straight_drive(scale_error: float, seed: int = 0):
    """A 140 m straight drive along x at 8 m/s, keyframes every 0.75 m; the SfM trajectory bulges
    0.35 m forward in the middle (monocular scale drift), RTK fixes only in the first and last 15 m."""
    rng = np.random.default_rng(seed)
    s = np.arange(0.0, 140.0, 0.75)
    truth = np.stack([s, np.full(len(s), -1.6), np.full(len(s), 1.6)], 1)
    bulge = 0.35 * np.sin(np.pi * s / s[-1]) ** 2
    world = truth + np.stack([bulge, np.zeros(len(s)), np.zeros(len(s))], 1) + rng.normal(0, 0.01, truth.shape)
    fixes = np.full(truth.shape, np.nan)
    rtk = (s < 15) | (s > s[-1] - 15)
    fixes[rtk] = truth[rtk] + rng.normal(0, 0.02, (rtk.sum(), 3))
    sig = np.full(truth.shape, 0.02)
    route_xy = np.array([[-50.0, 0.0], [250.0, 0.0]])
    # odometry: (1 + e) x the distance driven, white noise of 0.03 m/s at 50 Hz
    travel = s * (1 + scale_error) + np.cumsum(rng.normal(0, 0.03 * 0.02 * np.sqrt(0.75 / 8.0 * 50), len(s)))
    var = (0.03 * 0.02) ** 2 * 50 * s / 8.0
    return truth, world, fixes, sig, route_xy, np.array([0.0, 300.0]), (travel, var, np.zeros(len(s), int))


def test_odometry_distances_fix_the_along_track_bulge_and_estimate_the_scale_error():
    truth, world, fixes, sig, route_xy, route_ch, odo = _straight_drive(scale_error=0.015)
    cfg = GeorefConfig()
    d0, info0 = refine_along_route(world, fixes, sig, route_xy, route_ch, None, cfg)
    d1, info1 = refine_along_route(world, fixes, sig, route_xy, route_ch, None, cfg, odometry=odo)
    along0 = (world + d0 - truth)[:, 0]
    along1 = (world + d1 - truth)[:, 0]
    # the lane and the fixes at the ends cannot see the bulge: 0.14 m RMS; the odometry can
    assert np.sqrt(np.mean(along0 ** 2)) > 0.1
    assert np.sqrt(np.mean(along1 ** 2)) < 0.03
    o = info1["odometry"]
    assert o["observations"] == 46 and o["keyframes_covered"] >= len(truth) - 3  # 3 m apart (the last short of one)
    assert abs(o["scale_error"] - 0.015) < 3 * o["scale_error_sigma"] and o["scale_error_sigma"] < 0.001
    assert "odometry" not in info0 and not info0["along_observed"]["odometry"].any()
    # the claimed along-track sigma covers the error at the rate it claims (2 sigma: ~95 %)
    # (the smooth correction's, and each keyframe's own scatter as run_georef adds it: 1 cm here)
    scatter = keyframe_along_scatter(world + d1, truth[:, 0] / 8.0, np.arange(len(truth)))
    assert 0.007 < scatter < 0.014
    sig_along = np.hypot(np.sqrt(info1["keyframe_cov_m2"][:, 0, 0]), scatter)
    assert np.mean(np.abs(along1) <= 2 * sig_along) >= 0.9
    assert np.median(sig_along) < np.median(np.sqrt(info0["keyframe_cov_m2"][:, 0, 0]))


def test_along_backing_names_what_fixes_each_keyframe():
    centres = np.stack([np.arange(0.0, 100.0, 1.0), np.zeros(100), np.zeros(100)], 1)
    order = np.arange(100)
    gnss = (centres[:, 0] < 10) | (centres[:, 0] > 89)
    odo = np.zeros(100, bool)
    odo[:] = True
    backing = along_backing(centres, order, {"gnss": gnss, "walls": np.zeros(100, bool), "odometry": odo}, 10.0)
    assert backing[0] == "gnss" and backing[19] == "gnss" and backing[20] == "odometry" and backing[50] == "odometry"
    # odometry that no anchor reaches measures distances from nowhere: SfM alone
    odo_mid = (centres[:, 0] > 40) & (centres[:, 0] < 60)
    backing = along_backing(centres, order, {"gnss": gnss, "odometry": odo_mid}, 10.0)
    assert backing[50] == "sfm" and backing[25] == "sfm" and backing[5] == "gnss"
    walls = np.zeros(100, bool)
    walls[45] = True
    backing = along_backing(centres, order, {"gnss": gnss, "walls": walls, "odometry": odo_mid}, 3.0)
    assert backing[45] == "walls" and backing[55] == "odometry" and backing[30] == "sfm"


@pytest.fixture(scope="module")
def odometry_canyon(tmp_path_factory):
    """A small canyon project (ROS 2 MCAP drives with /odom) built twice on one SfM model: with
    the odometry (the default) and without it."""
    from geoloc_studio.mapping.build import BuildConfig, build_map
    from geoloc_studio.mapping.georef import GeorefConfig
    from geoloc_studio.mapping.jobs import build_inputs, workspace_for
    from geoloc_studio.mapping.keyframes import KeyframeConfig
    from geoloc_studio.mapping.sfm import SfmConfig
    from geoloc_studio.project import Project
    from mapping_fixtures import Canyon, write_canyon_project

    root = tmp_path_factory.mktemp("odo-canyon")
    truths = write_canyon_project(root, Canyon(length_m=120.0, open_m=25.0, bearing_deg=-35.0, seed=5), step_m=1.2,
                                  qa_step_m=6.0)
    project = Project.load(root)
    inputs = build_inputs(project, "seg-c", "mapping")
    ws = workspace_for(project, "seg-c", "mapping")
    cfg = BuildConfig(keyframes=KeyframeConfig(spacing_m=1.2), sfm=SfmConfig(max_num_features=1500))
    with_odo = build_map(inputs, ws, root / "pack-odo", cfg)
    without = build_map(inputs, ws, root / "pack-plain",
                        BuildConfig(keyframes=cfg.keyframes, sfm=cfg.sfm, georef=GeorefConfig(use_odometry=False)))
    return {"root": root, "truth": truths["mapping"], "with": with_odo, "without": without, "project": project}


def _along_errors(pack_dir, truth):
    from geoloc_studio.mapping.mappack import MapPack
    from geoloc_studio.mapping.relocalise import reference_positions

    kf = MapPack.open(pack_dir).keyframes()
    order = np.argsort(kf["stamps_s"])
    ref = reference_positions(kf["stamps_s"][order], truth)
    t = np.gradient(ref[:, :2], axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    along = ((kf["centres_m"][order] - ref)[:, :2] * t).sum(1)
    return along, kf["sigma_m"][order, 0], np.asarray(kf["along_backed_by"])[order]


@pytest.mark.slow
def test_canyon_odometry_backs_the_middle_and_its_sigma_covers_the_error(odometry_canyon):
    from geoloc_studio.mapping.mappack import MapPack

    assert odometry_canyon["without"].skipped == ["keyframes", "sfm"]  # turning it off reruns georef on
    m_odo = MapPack.open(odometry_canyon["root"] / "pack-odo").manifest
    m_plain = MapPack.open(odometry_canyon["root"] / "pack-plain").manifest
    odo = m_odo["georef"]["refined"]["odometry"]
    # the truth: the canyon mapping drive's wheel odometry runs 1.65 % long (tyre radius)
    assert odo["topic"] == "/odom" and abs(odo["scale_error"] - 0.0165) < max(3 * odo["scale_error_sigma"], 0.002)
    assert "odometry" not in m_plain["georef"]["refined"]
    u_odo, u_plain = m_odo["georef"]["uncertainty"], m_plain["georef"]["uncertainty"]
    # without odometry the middle of the canyon rests on SfM alone; with it, on the distance driven
    assert u_plain["along_sfm_only_m"] and u_plain["along_backed_by_keyframes"]["sfm"] > 0
    assert not u_odo["along_sfm_only_m"] and u_odo["along_backed_by_keyframes"]["odometry"] > 0
    assert u_odo["along_backed_by_keyframes"]["sfm"] == 0
    assert "wheel odometry from an anchor at" in " ".join(MapPack.open(odometry_canyon["root"] / "pack-odo")
                                                          .info.describe_uncertainty())
    for pack in ("pack-odo", "pack-plain"):  # the claimed 1 sigma: 2 sigma holds ~95 % of the keyframes
        along, sig, _backing = _along_errors(odometry_canyon["root"] / pack, odometry_canyon["truth"])
        assert np.mean(np.abs(along) <= 2 * sig) >= 0.9, (pack, np.mean(np.abs(along) <= 2 * sig))
    along_odo, *_ = _along_errors(odometry_canyon["root"] / "pack-odo", odometry_canyon["truth"])
    along_plain, *_ = _along_errors(odometry_canyon["root"] / "pack-plain", odometry_canyon["truth"])
    assert np.sqrt(np.mean(along_odo ** 2)) <= np.sqrt(np.mean(along_plain ** 2)) + 0.002


@pytest.mark.slow
def test_relocalise_says_what_it_compares_against_and_what_backs_the_map(odometry_canyon):
    import shutil

    from geoloc_studio.mapping.relocalise import relocalise_project

    root, project = odometry_canyon["root"], odometry_canyon["project"]
    shutil.copytree(root / "pack-odo", root / "maps" / "seg-c", dirs_exist_ok=True)
    run = relocalise_project(project, "seg-c", "qa", every=3, save=False)
    assert run["compared_against"].startswith("camera centres from drives/qa.gt.csv (the drive's ground truth)")
    assert run["map_uncertainty"]["along_backed_by_share"].get("odometry", 0) > 0
    (root / "drives" / "qa.gt.csv").rename(root / "drives" / "qa.gt.hidden")
    try:
        run = relocalise_project(project, "seg-c", "qa", every=3, save=False)
    finally:
        (root / "drives" / "qa.gt.hidden").rename(root / "drives" / "qa.gt.csv")
    assert run["compared_against"].startswith("accuracy unknown: no reference trajectory")
    assert run["summary"]["median_error_m"] is None
