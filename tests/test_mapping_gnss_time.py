"""GNSS positions at frame stamps: interpolation along the fix sequence, gap flags, the receiver's
time offset (applied and estimated), and one placement of frames for coverage and the build."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geoloc_studio.mapping.frames import Camera, GnssFix
from geoloc_studio.mapping.gnss_time import estimate_time_offset, fixes_at
from geoloc_studio.mapping.keyframes import KeyframeConfig, place_drive_frames, run_keyframes
from mapping_fixtures import ORIGIN_M, Street, level_rotation


def _truth(t_s: np.ndarray) -> np.ndarray:
    """A vehicle at 8 m/s along x, swaying 0.5 m in y with a 4 s period (positions (n, 3))."""
    t = np.asarray(t_s, float)
    return np.stack([8.0 * t, 0.5 * np.sin(2 * np.pi * t / 4.0), np.full_like(t, 10.0)], 1)


def _fixes(t_s, lag_s: float = 0.0, sigma: float = 0.02, status: int = 2) -> list[GnssFix]:
    """Fixes at ``t_s`` stamped ``lag_s`` late: the fix stamped T holds the position at T - lag."""
    p = _truth(np.asarray(t_s) - lag_s)
    return [GnssFix(float(t), *map(float, q), status=status, sigma_h_m=sigma, sigma_v_m=2 * sigma) for t, q in zip(t_s, p)]


def test_frame_position_is_interpolated_at_its_stamp_not_the_nearest_fix():
    fix_t = np.arange(0.0, 3.0, 0.1)  # 10 Hz
    frames_t = fix_t[:-1] + 0.049  # 49 ms after a fix: the nearest fix is 0.39 m back at 8 m/s
    at = fixes_at(frames_t, _fixes(fix_t))
    err = np.linalg.norm(at.xyz_m - _truth(frames_t), axis=1)
    assert err.max() < 0.005  # the sway's curvature over 0.1 s, not 0.39 m
    assert (at.status == 2).all() and not at.flagged.any()
    assert np.allclose(at.gap_s, 0.1)
    np.testing.assert_allclose(at.velocity_m_s[:, 0], 8.0, atol=1e-6)
    rec = at.record(3)
    assert rec["interpolated"] and rec["gap_flagged"] is False and rec["x_m"] == pytest.approx(at.xyz_m[3, 0])


def test_gaps_are_flagged_and_their_sigma_inflated_and_no_fix_epochs_skipped():
    fix_t = np.array([0.0, 0.1, 0.2, 1.4, 1.5])
    fixes = _fixes(fix_t)
    fixes.insert(3, GnssFix(0.8, math.nan, math.nan, math.nan, status=-1))  # a no-fix epoch in the gap
    at = fixes_at(np.array([0.15, 0.8, 1.45, 2.0, -0.1]), fixes, max_gap_s=0.5)
    assert at.flagged.tolist() == [False, True, False, False, False]
    assert at.gap_s[1] == pytest.approx(1.2)
    # a 1.2 s gap: the interpolation may be 3 m/s^2 x 1.2^2 / 8 = 0.54 m off; its sigma says so
    assert at.sigma_h_m[1] == pytest.approx(math.hypot(0.02, 3.0 * 1.44 / 8), rel=1e-6)
    assert at.sigma_h_m[0] < 0.03
    assert at.valid.tolist() == [True, True, True, False, False]  # beyond the sequence: no position
    assert at.record(3) is None


def test_a_configured_receiver_lag_is_applied():
    fix_t = np.arange(0.0, 3.0, 0.1)
    frames_t = np.arange(0.5, 2.5, 0.137)
    late = _fixes(fix_t, lag_s=0.08)
    off = np.linalg.norm(fixes_at(frames_t, late).xyz_m - _truth(frames_t), axis=1)
    on = np.linalg.norm(fixes_at(frames_t, late, offset_s=0.08).xyz_m - _truth(frames_t), axis=1)
    assert off.min() > 0.6  # 8 m/s x 0.08 s
    assert on.max() < 0.005


def _map_of(p: np.ndarray, seed: int = 1) -> np.ndarray:
    """``p`` in an arbitrary SfM frame (scale, rotation, translation), with 1 cm of noise."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    return 0.3 * (p + rng.normal(scale=0.01, size=p.shape)) @ q.T + [5.0, -2.0, 1.0]


def test_receiver_lag_is_estimated_where_speed_changes_and_not_claimed_where_it_cannot_be():
    fix_t = np.arange(0.0, 20.0, 0.1)
    # speed ramps from 2 to 12 m/s with a turn: a lag moves fixes by v x lag, not one constant shift
    def path(t):
        s = 2 * t + 0.25 * t**2
        return np.stack([s * np.cos(0.02 * s), s * np.sin(0.02 * s), np.zeros_like(t)], 1)
    lag = 0.06
    fixes = [GnssFix(float(t), *map(float, q), 2, 0.02, 0.04) for t, q in zip(fix_t, path(fix_t - lag))]
    frames_t = np.arange(0.3, 19.5, 0.25)
    at = fixes_at(frames_t, fixes)
    est = estimate_time_offset(_map_of(path(frames_t)), at.xyz_m, at.velocity_m_s, at.sigma_h_m)
    assert est.identifiable and est.offset_s == pytest.approx(lag, abs=0.01)
    assert est.rmse_at_best_m < 0.5 * est.rmse_at_configured_m

    # a straight street at constant speed: the lag is a shift along it, which the fit absorbs
    straight = [GnssFix(float(t), 8.0 * (t - lag), 0.0, 0.0, 2, 0.02, 0.04) for t in fix_t]
    at = fixes_at(frames_t, straight)
    p = np.stack([8.0 * frames_t, np.zeros_like(frames_t), np.zeros_like(frames_t)], 1)
    est = estimate_time_offset(_map_of(p), at.xyz_m, at.velocity_m_s, at.sigma_h_m)
    assert not est.identifiable


def test_only_frames_between_good_fixes_near_the_route_are_placed():
    route = np.array([[0.0, 0.0], [300.0, 0.0]])
    chain = np.array([0.0, 300.0])
    fix_t = np.arange(0.0, 10.0, 0.1)
    fixes = _fixes(fix_t)
    fixes[:20] = _fixes(fix_t[:20], sigma=1.5, status=0)  # float at the start: no chainage from them
    fixes[-10:] = [GnssFix(f.stamp_s, f.x_m, f.y_m + 40.0, f.z_m, 2, 0.02, 0.04) for f in fixes[-10:]]  # another street
    stamps = np.arange(0.05, 10.0, 0.1)
    ch, _, _ = place_drive_frames(stamps, fixes, route, chain, KeyframeConfig())
    placed = np.isfinite(ch)
    assert not placed[stamps < 2.0].any() and not placed[stamps > 8.95].any()
    assert placed[(stamps > 2.0) & (stamps < 8.9)].all()
    np.testing.assert_allclose(ch[placed], 8.0 * stamps[placed], atol=0.01)


def test_keyframes_carry_the_fix_read_at_their_stamp(tmp_path):
    """The keyframe stage's fixes are the sequence interpolated at each frame's stamp (+ lag)."""
    from geoloc_studio.mapping.frames import Frame
    from geoloc_studio.mapping.keyframes import load_keyframes

    street = Street(length_m=30)
    camera = Camera(160, 120, 133.0, 133.0, 80.0, 60.0)
    speed = 6.0
    frame_t = 1000.0 + np.arange(0.0, 4.0, 0.2) + 0.043  # camera 43 ms after a GNSS epoch
    frames = []
    for t in frame_t:
        x = speed * (t - 1000.0)
        frames.append(Frame(float(t), street.render(np.array([x, -1.8, 1.6]), level_rotation(0.0), camera)))
    fix_t = 1000.0 + np.arange(-0.5, 5.0, 0.1)
    lag = 0.05
    fixes = [GnssFix(float(t), *(ORIGIN_M + np.array([speed * (t - lag - 1000.0), -1.8, 1.6])), 2, 0.02, 0.04) for t in fix_t]
    route = ORIGIN_M[:2] + np.array([[-30.0, 0.0], [200.0, 0.0]])
    cfg = KeyframeConfig(spacing_m=1.0, gnss_time_offset_s=lag)
    run_keyframes(frames, fixes, camera, route, np.array([0.0, 230.0]), (30.0, 54.0), tmp_path, "k", cfg)
    kfs = load_keyframes(tmp_path)["keyframes"]
    assert len(kfs) >= 15  # one per frame (1.2 m apart)
    for k in kfs:
        true_x = ORIGIN_M[0] + speed * (k["stamp_s"] - 1000.0)
        assert k["fix"]["x_m"] == pytest.approx(true_x, abs=0.002)  # nearest-fix: 0.26 m or 0.34 m off
        assert k["fix"]["interpolated"] and not k["fix"]["gap_flagged"]


def test_drive_coverage_counts_the_frames_a_build_places(tmp_path):
    """RTK for the first 60 m, then float fixes (1.5 m sigma) to the end: coverage used to count
    the float stretch's frames (fixes up to 5 m sigma) that the build then could not place."""
    import json

    from pyproj import Transformer

    from drives_fixtures import T0_NS, jpeg
    from geoloc_studio.drives.coverage import project_coverage
    from geoloc_studio.drives.write import DriveWriter
    from geoloc_studio.mapping.jobs import build_inputs
    from geoloc_studio.mapping.relocalise import drive_frames_in_window
    from geoloc_studio.project import Project

    x0, y0 = 530000.0, 180000.0
    (tmp_path / "route.geojson").write_text(json.dumps({
        "type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::27700"}},
        "features": [{"type": "Feature", "properties": {},
                      "geometry": {"type": "LineString", "coordinates": [[x0, y0], [x0 + 300, y0]]}}]}))
    (tmp_path / "project.toml").write_text(
        'schema_version = 1\nname = "cov"\ncrs = "EPSG:27700"\n\n[inputs]\ndsm = ["dsm.tif"]\n'
        'elements = ["tle.txt"]\n\n[inputs.route]\npath = "route.geojson"\n\n'
        '[[inputs.drives]]\nname = "d"\npath = "d.mcap"\n\n[forecast]\nmargin_m = 10.0\n\n'
        '[[segments]]\nid = "seg-a"\nstart_m = 40.0\nend_m = 80.0\nmode = "visual"\nsource = "manual"\n\n'
        '[[segments]]\nid = "seg-b"\nstart_m = 100.0\nend_m = 140.0\nmode = "visual"\nsource = "manual"\n')
    to_ll = Transformer.from_crs("EPSG:27700", "EPSG:4326", always_xy=True).transform
    with DriveWriter(tmp_path / "d.mcap", "ros2") as w:
        w.camera_info(T0_NS, np.array([[20.0, 0, 8], [0, 20.0, 6], [0, 0, 1]]), 16, 12, D=(0, 0, 0, 0, 0))
        for k in range(160):  # 1 m per 0.1 s
            t = T0_NS + k * 100_000_000
            lon, lat = to_ll(x0 + k, y0 - 1.6)
            var = 4e-4 if k < 60 else 2.25
            w.navsat_fix(t, lat, lon, 50.0, 2 if k < 60 else 0, [var, 0, 0, 0, var, 0, 0, 0, 2 * var])
            if k >= 20:
                w.compressed_image(t + 30_000_000, jpeg(k, 16, 12))
    project = Project.load(tmp_path)
    rows = {r.segment_id: r for r in project_coverage(project)}
    for seg in ("seg-a", "seg-b"):
        inputs = build_inputs(project, seg, "d")
        frames, fixes, _ = inputs.load_drive()
        placed = drive_frames_in_window(frames, fixes, inputs.route_xy_m, inputs.route_chainage_m, inputs.window_m)
        assert rows[seg].frames == len(placed), seg
    # chainage 30.3-58.3 m: frames 30 ms after an epoch, up to the last RTK fix at 59 m (the frame
    # 30 ms after it lies beyond the good fixes: no build can place it)
    assert rows["seg-a"].frames == 29
    assert rows["seg-b"].frames == 0 and not rows["seg-b"].covered
