import numpy as np
import pytest

from geoloc_studio.forecast.visibility import dop, horizon_at_deg


def unit(az_deg, el_deg):
    az, el = np.radians(az_deg), np.radians(el_deg)
    return np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])


def test_zenith_plus_three_on_the_horizon_by_hand():
    # G^T G position block after eliminating the clock: diag(1.5, 1.5, 1) - (0,0,1)(0,0,1)^T / 4
    u = unit([0, 0, 120, 240], [90, 0, 0, 0])
    pdop, hdop, vdop = dop(u, np.ones(4, bool), np.zeros(4, int))
    assert hdop == pytest.approx(np.sqrt(4 / 3))
    assert vdop == pytest.approx(np.sqrt(4 / 3))
    assert pdop == pytest.approx(np.sqrt(8 / 3))


def test_one_clock_per_constellation_matches_the_full_normal_matrix():
    rng = np.random.default_rng(3)
    az, el = rng.uniform(0, 360, 12), rng.uniform(10, 85, 12)
    group = np.array([0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 3, 3])
    use = rng.uniform(size=12) > 0.2
    u = unit(az, el)
    g = np.zeros((12, 3 + 4))
    g[:, :3] = u.T
    g[np.arange(12), 3 + group] = 1.0
    g = g[use]
    g = g[:, np.r_[True, True, True, np.bincount(group[use], minlength=4) > 0]]
    q = np.linalg.inv(g.T @ g)
    pdop, hdop, vdop = dop(u, use, group)
    assert pdop == pytest.approx(np.sqrt(q[0, 0] + q[1, 1] + q[2, 2]))
    assert hdop == pytest.approx(np.sqrt(q[0, 0] + q[1, 1]))
    assert vdop == pytest.approx(np.sqrt(q[2, 2]))


def test_too_few_satellites_for_the_clocks_is_inf_and_batches_work():
    u = unit([0, 90, 180, 270, 45], [20, 35, 50, 65, 80])
    use = np.array([[1, 1, 1, 1, 0], [1, 1, 1, 1, 1], [1, 1, 1, 0, 0]], bool)
    p, _h, _v = dop(np.repeat(u[:, None, :], 3, axis=1), use, np.array([0, 0, 0, 0, 1]))
    assert np.isfinite(p[0]) and np.isinf(p[2])
    # a lone satellite of a second constellation only pays for its own clock
    assert p[1] == pytest.approx(p[0])


def test_mask_interpolates_between_azimuth_steps():
    h = np.array([[0.0, 10.0, 20.0, 30.0], [5.0, 5.0, 5.0, 5.0]])  # steps of 90 deg
    got = horizon_at_deg(h, 90.0, np.array([0, 0, 0, 1]), np.array([45.0, 315.0, 360.0, 200.0]))
    np.testing.assert_allclose(got, [5.0, 15.0, 0.0, 5.0])
