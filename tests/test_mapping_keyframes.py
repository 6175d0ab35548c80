"""Keyframe selection over arrays: GNSS chainage spacing, image-motion spacing, blur, duplicates."""

from __future__ import annotations

import numpy as np
import pytest

from geoloc_studio.mapping.gnss_time import place_frames
from geoloc_studio.mapping.keyframes import (
    KeyframeConfig,
    extend_window,
    select_keyframes,
)
from geoloc_studio.route.geometry import project_onto_route


def test_spacing_follows_gnss_chainage_where_backed():
    chain = np.arange(0, 20, 0.1)  # 10 Hz at 1 m/s
    flow = np.full(len(chain), 1.5)
    idx, stats = select_keyframes(chain, np.ones(len(chain), bool), flow, np.ones(len(chain)), KeyframeConfig(spacing_m=0.75))
    steps = np.diff(chain[idx])
    # the frame nearest the target travel each time: 0.7 / 0.8 m, 0.75 m on average
    assert np.all((steps >= 0.65) & (steps <= 0.85)) and abs(steps.mean() - 0.75) < 0.02
    assert abs(stats["flow_px_per_m"] - 15.0) < 1e-6
    # frames 0.9 m apart (9 m/s at 10 Hz): every frame, not every second one (1.8 m)
    chain = np.arange(0, 90, 0.9)
    idx, _ = select_keyframes(chain, np.ones(len(chain), bool), np.full(len(chain), 30.0), np.ones(len(chain)),
                              KeyframeConfig(spacing_m=0.75))
    assert len(idx) == len(chain)
    idx, _ = select_keyframes(chain, np.zeros(len(chain), bool), np.full(len(chain), 30.0), np.ones(len(chain)),
                              KeyframeConfig(spacing_m=0.75, flow_px_per_keyframe=25.0))
    assert len(idx) == len(chain)


def test_the_default_takes_every_second_frame_of_a_drive_with_frames_0_8_m_apart():
    """The default spacing (1.5 m, session 9: the mapping's cost grows with the keyframes squared)
    takes every 2nd frame of the sample drives (8 m/s at 10 Hz), by GNSS chainage and by image
    motion alike (the sample's seg-002 is mostly placed by image motion)."""
    chain = np.arange(0, 80, 0.8)
    flow = np.full(len(chain), 0.8 * 38.0)  # seg-002's calibration: 38 px per metre
    idx, _ = select_keyframes(chain, np.ones(len(chain), bool), flow, np.ones(len(chain)), KeyframeConfig())
    assert np.all(np.diff(idx)[:-1] == 2)  # the last frame is taken short of the target (nothing follows it)
    backed = np.zeros(len(chain), bool)
    backed[:20] = True  # a good stretch to calibrate the pixels per metre on, then image motion
    idx, stats = select_keyframes(chain, backed, flow, np.ones(len(chain)), KeyframeConfig())
    assert abs(stats["flow_px_per_keyframe"] - 1.5 * 38.0) < 1e-6
    assert np.all(np.diff(idx)[:-1][idx[1:-1] > 20] == 2)


def test_image_motion_spaces_keyframes_where_gnss_is_bad():
    chain = np.arange(0, 40, 0.1)
    backed = (chain < 10) | (chain > 30)
    flow = np.full(len(chain), 2.0)  # 20 px per metre
    # Inside the canyon the (time-interpolated) chainage is unreliable; spacing comes from flow.
    noisy = chain + np.where(backed, 0.0, np.random.default_rng(0).normal(scale=3.0, size=len(chain)))
    idx, stats = select_keyframes(noisy, backed, flow, np.ones(len(chain)), KeyframeConfig(spacing_m=1.0))
    inside = idx[~backed[idx]]
    assert abs(stats["flow_px_per_keyframe"] - 20.0) < 1e-6
    assert np.all(np.abs(np.diff(chain[inside]) - 1.0) < 0.11)


def test_blurred_and_stationary_frames_are_skipped():
    n = 100
    chain = np.concatenate([np.arange(0, 5, 0.1), np.full(50, 5.0) + np.random.default_rng(1).normal(0, 0.4, 50)])
    flow = np.concatenate([np.full(50, 1.0), np.zeros(50)])  # the vehicle stops, GNSS jitters
    sharp = np.ones(n)
    sharp[[8, 9, 10]] = 0.1
    idx, stats = select_keyframes(chain, np.ones(n, bool), flow, sharp, KeyframeConfig(spacing_m=0.5))
    assert not set(idx) & {8, 9, 10}
    assert idx.max() <= 50  # nothing from the stop
    assert stats["blurred"] == 3 and stats["duplicates"] >= 45


def test_frame_chainage_interpolates_between_good_fixes():
    fix_t = np.array([0.0, 0.1, 0.2, 5.0, 5.1])
    fix_c = np.array([100.0, 101.0, 102.0, 150.0, 151.0])
    chain, backed = place_frames(np.array([0.05, 2.5, 5.05, -0.5, 6.0]), fix_t, fix_c, max_fix_gap_s=1.0)
    np.testing.assert_allclose(chain[:3], [100.5, 125.0, 150.5])
    assert backed.tolist() == [True, False, True, False, False]
    # before the first or after the last good fix a build cannot place a frame (it used to get
    # the chainage of the nearest end and fall inside a window it was never in)
    assert np.isnan(chain[3:]).all()


def test_project_to_route_on_a_polyline():
    route = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    on_route = project_onto_route(np.array([[5.0, 1.0], [11.0, 4.0]]), route, np.array([0.0, 10.0, 20.0]))
    chain, off = on_route.chainage_m, on_route.distance_m
    np.testing.assert_allclose(chain, [5.0, 14.0])
    np.testing.assert_allclose(off, [1.0, 1.0])


def test_window_ends_move_out_to_good_fixes():
    """After a canyon RTK comes back late: the window's far end moves out to take in 15 m of good
    fixes (at most 60 m); an end that already holds them stays; with none nearby it stays too."""
    seg, win = (867.5, 1477.5), (847.5, 1497.5)
    before = np.arange(800.0, 870.0, 0.9)
    after = np.arange(1502.0, 1600.0, 0.9)
    lo, hi = extend_window(win, seg, np.r_[before, after], 15.0, 60.0)
    assert lo == 847.5
    assert hi == pytest.approx(1502.0 + 15.0, abs=0.9)
    # RTK only 50 m beyond the end: capped at 60 m of extension, as far as the fixes go
    lo, hi = extend_window(win, seg, np.r_[before, np.arange(1547.0, 1556.0, 0.9)], 15.0, 60.0)
    assert hi == pytest.approx(1555.1, abs=0.9) and hi <= win[1] + 60.0
    # nothing good within reach: unchanged
    assert extend_window(win, seg, before, 15.0, 60.0) == (847.5, 1497.5)
    # a few good fixes just inside the window, not 15 m of them: the start moves out to the earlier ones
    lo, _ = extend_window(win, seg, np.r_[np.arange(830.0, 845.0, 1.0), np.arange(850.0, 856.0, 1.0)], 15.0, 60.0)
    assert lo == pytest.approx(840.0, abs=1.0)


def test_blur_is_judged_against_the_neighbouring_frames():
    """A drive out of a busy canyon onto a plain square: sharpness falls to a third, gradually;
    none of that is blur. One frame far below its neighbours is."""
    n = 300
    chain = np.arange(n) * 0.9
    sharp = np.where(np.arange(n) < 150, 1400.0, 420.0) + np.random.default_rng(2).normal(0, 20, n)
    sharp[220] = 100.0
    idx, stats = select_keyframes(chain, np.ones(n, bool), np.full(n, 30.0), sharp, KeyframeConfig(spacing_m=0.75))
    assert stats["blurred"] == 1 and 220 not in idx
    assert len(idx) == n - 1
