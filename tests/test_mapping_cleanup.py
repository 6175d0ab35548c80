"""The point budget of cleanup: per 10 m of route, longest tracks first, and a budget of its own
beyond the segment's window (what the cameras at the ends see across a square)."""

from __future__ import annotations

import numpy as np

from geoloc_studio.mapping.cleanup import CleanupConfig, clean_points


def test_budget_beyond_the_window_is_its_own():
    rng = np.random.default_rng(0)
    n = 30000  # facade-like points along 300 m of a straight route, 8 m either side
    x = rng.uniform(0.0, 300.0, n)
    pts = np.column_stack([x, rng.choice([-8.0, 8.0], n) + rng.normal(0, 0.3, n), rng.uniform(0.5, 15.0, n)])
    track, err = rng.integers(3, 20, n), rng.uniform(0.1, 1.5, n)
    route_xy, route_chain = np.array([[-50.0, 0.0], [400.0, 0.0]]), np.array([0.0, 450.0])  # chainage = x + 50
    window = (150.0, 250.0)  # x 100-200

    def per_bin(config):
        idx, _ = clean_points(pts, track, err, np.array([[0.0, 0.0, 1.6]]), route_xy, route_chain, window, config)
        chain = pts[idx, 0] + 50.0
        return {int(b): int(c) for b, c in zip(*np.unique(np.floor(chain / 10) * 10, return_counts=True))}

    same = per_bin(CleanupConfig(max_points_per_100m=1200))
    assert set(same.values()) == {120}
    own = per_bin(CleanupConfig(max_points_per_100m=900, max_points_per_100m_outside=1200))
    assert all(c == (90 if 150 <= b < 250 else 120) for b, c in own.items())
    assert min(own) < 150 and max(own) >= 250  # both ends' look-ahead kept


def test_the_range_relative_outlier_test_keeps_the_far_field():
    """Facades seen close up are dense; what lies beyond the run's end, seen only from afar, is
    as sparse as its range makes it. The global statistical test drops that far field with the
    stray points; the range-relative one keeps it and still drops the strays (docs/mapping.md:
    an octave-0 canyon's last QA frames, 44 -> 54 of 59 relocalised)."""
    rng = np.random.default_rng(1)
    cams = np.column_stack([np.arange(0.0, 100.0, 0.75), np.full(134, -1.8), np.full(134, 1.6)])
    n = 6000  # facades 8 m either side along the run (x 0-100), 0.2-0.5 m apart
    near = np.column_stack([rng.uniform(0.0, 100.0, n), rng.choice([-8.0, 8.0], n) + rng.normal(0, 0.05, n),
                            rng.uniform(0.5, 12.0, n)])
    m = 300  # beyond the end (x 120-160), 20-60 m from the last keyframe: ~1.5 m apart
    far = np.column_stack([rng.uniform(120.0, 160.0, m), rng.choice([-8.0, 8.0], m) + rng.normal(0, 0.3, m),
                           rng.uniform(0.5, 12.0, m)])
    stray = np.column_stack([rng.uniform(10.0, 90.0, 30), rng.uniform(-6.0, 6.0, 30), rng.uniform(4.0, 14.0, 30)])
    pts = np.concatenate([near, far, stray])
    track, err = np.full(len(pts), 5), np.full(len(pts), 0.5)
    route_xy, route_chain = np.array([[-50.0, 0.0], [300.0, 0.0]]), np.array([0.0, 350.0])
    window = (50.0, 150.0)  # x 0-100

    def kept(test):
        config = CleanupConfig(outlier_test=test, voxel_m=0.0, max_points_per_100m=None)
        idx, _ = clean_points(pts, track, err, cams, route_xy, route_chain, window, config)
        is_kept = np.zeros(len(pts), bool)
        is_kept[idx] = True
        return is_kept[n:n + m].mean(), is_kept[n + m:].mean(), is_kept[:n].mean()

    far_g, stray_g, _ = kept("global")
    far_d, stray_d, near_d = kept("depth")
    assert far_g < 0.5 and far_d > 0.9 and stray_g < 0.3
    assert stray_d < 0.3 and near_d > 0.95
