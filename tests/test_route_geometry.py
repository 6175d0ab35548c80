"""route.geometry: the one projection onto the route is exact, placement in time bridges gaps."""

from __future__ import annotations

import numpy as np
import pytest

from geoloc_studio.route.geometry import good_fixes, place_in_time, project_onto_route


def _brute_force(p: np.ndarray, route: np.ndarray):
    a, d = route[:-1], np.diff(route, axis=0)
    len2 = (d**2).sum(1)
    t = np.clip(((p[:, None, :] - a[None]) * d[None]).sum(2) / len2[None], 0.0, 1.0)
    dist = np.linalg.norm(p[:, None, :] - (a[None] + t[..., None] * d[None]), axis=2)
    seg = dist.argmin(1)
    cum = np.concatenate([[0.0], np.cumsum(np.sqrt(len2))])
    rows = np.arange(len(p))
    return cum[seg] + t[rows, seg] * np.sqrt(len2[seg]), dist[rows, seg]


@pytest.mark.parametrize("seed", range(6))
def test_projection_equals_the_exhaustive_search(seed):
    rng = np.random.default_rng(seed)
    # A wandering route with long and very short segments, and points near it and far away.
    steps = rng.normal(0.0, 1.0, (60, 2)) * rng.choice([0.3, 4.0, 40.0], (60, 1))
    route = np.cumsum(np.vstack([[0.0, 0.0], steps]), axis=0)
    p = np.vstack([route[rng.integers(0, len(route), 300)] + rng.normal(0, 3.0, (300, 2)),
                   rng.uniform(route.min(0) - 200, route.max(0) + 200, (100, 2))])
    got = project_onto_route(p, route)
    chain, dist = _brute_force(p, route)
    np.testing.assert_allclose(got.distance_m, dist, atol=1e-9)
    # Where two segments are equally near (inside of a bend) either chainage is right: compare
    # the points whose nearest segment is unique.
    unique = np.abs(got.distance_m - dist) < 1e-9
    np.testing.assert_allclose(got.chainage_m[unique], chain[unique], atol=1e-6)
    assert (np.abs(got.lateral_m) <= got.distance_m + 1e-9).all()  # equal except beyond the route's ends


def test_lateral_sign_normal_and_repeated_vertices():
    route = np.array([[0.0, 0.0], [0.0, 10.0], [0.0, 10.0], [10.0, 10.0]])  # north, a repeated vertex, then east
    got = project_onto_route(np.array([[1.0, 5.0], [-2.0, 3.0], [5.0, 9.0], [12.0, 10.0]]), route)
    np.testing.assert_allclose(got.chainage_m, [5.0, 3.0, 15.0, 20.0])
    np.testing.assert_allclose(got.lateral_m, [1.0, -2.0, 1.0, 0.0])
    np.testing.assert_allclose(got.distance_m, [1.0, 2.0, 1.0, 2.0])
    assert list(got.segment) == [0, 0, 2, 2]  # the polyline's own numbering, the repeated vertex skipped
    np.testing.assert_allclose(got.normal_xy[:2], [[1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(got.normal_xy[2:], [[0.0, -1.0], [0.0, -1.0]])
    # Given vertex chainages are used as they are (e.g. a route that starts at 100 m).
    shifted = project_onto_route(np.array([[1.0, 5.0]]), route, np.array([100.0, 110.0, 110.0, 120.0]))
    assert shifted.chainage_m[0] == pytest.approx(105.0)


def test_place_in_time_bridges_a_gap_and_says_where_fixes_back_it():
    fix_t = np.array([0.0, 1.0, 2.0, 8.0, 9.0])
    fix_c = np.array([0.0, 10.0, 20.0, 80.0, 90.0])
    chain, inside, backed = place_in_time(np.array([-1.0, 0.5, 5.0, 8.5, 10.0]), fix_t, fix_c, max_fix_gap_s=1.0)
    np.testing.assert_allclose(chain, [0.0, 5.0, 50.0, 85.0, 90.0])
    assert list(inside) == [False, True, True, True, False]
    assert list(backed) == [False, True, False, True, False]
    none = place_in_time(np.array([1.0]), np.zeros(0), np.zeros(0))
    assert np.isnan(none[0][0]) and not none[1][0] and not none[2][0]


def test_good_fix_rule():
    ok = good_fixes(np.array([2, 0, -1, 2, 1]), np.array([0.02, 0.4, 0.01, np.nan, 0.3]), 0.3)
    assert list(ok) == [True, False, False, False, True]
