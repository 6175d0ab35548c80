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
        idx, _ = clean_points(pts, track, err, np.array([1.6]), route_xy, route_chain, window, config)
        chain = pts[idx, 0] + 50.0
        return {int(b): int(c) for b, c in zip(*np.unique(np.floor(chain / 10) * 10, return_counts=True))}

    same = per_bin(CleanupConfig(max_points_per_100m=1200))
    assert set(same.values()) == {120}
    own = per_bin(CleanupConfig(max_points_per_100m=900, max_points_per_100m_outside=1200))
    assert all(c == (90 if 150 <= b < 250 else 120) for b, c in own.items())
    assert min(own) < 150 and max(own) >= 250  # both ends' look-ahead kept
