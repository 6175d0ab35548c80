"""`[forecast] clock_model` (issue 14, Deliver 6): one clock per constellation or one clock."""

from __future__ import annotations

import numpy as np
import pytest

from geoloc_studio.forecast.visibility import clock_groups, dop
from geoloc_studio.project.model import ForecastSettings
from geoloc_studio.project.schema import ValidationError


def unit(az_deg, el_deg):
    az, el = np.radians(az_deg), np.radians(el_deg)
    return np.array([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])


def test_setting_is_validated():
    assert ForecastSettings().clock_model == "per_constellation"
    assert ForecastSettings(clock_model="single").clock_model == "single"
    with pytest.raises(ValidationError, match="per_constellation"):
        ForecastSettings(clock_model="two")


def test_groups():
    const = np.array(["gps", "galileo", "gps", "beidou"])
    g = clock_groups(const, "per_constellation")
    assert g[0] == g[2] and len({g[0], g[1], g[3]}) == 3
    assert (clock_groups(const, "single") == 0).all()
    with pytest.raises(ValueError, match="unknown clock_model"):
        clock_groups(const, "none")


def test_one_clock_solves_what_four_clocks_cannot():
    # two satellites of each of GPS and Galileo, one GLONASS: 5 measurements
    u = np.stack([unit(a, e) for a, e in [(0, 60), (120, 30), (240, 40), (60, 20), (300, 70)]], axis=1)
    const = np.array(["gps", "gps", "galileo", "galileo", "glonass"])
    use = np.ones(5, bool)
    per = dop(u, use, clock_groups(const, "per_constellation"))
    one = dop(u, use, clock_groups(const, "single"))
    assert np.isinf(per[0])  # 3 position + 3 clocks > 5 measurements
    assert np.isfinite(one[0]) and 1.0 < one[0] < 10.0


def test_one_clock_never_worsens_dop():
    rng = np.random.default_rng(4)
    const = np.array(["gps"] * 4 + ["galileo"] * 4 + ["beidou"] * 4)
    for _ in range(50):
        u = np.stack([unit(a, e) for a, e in zip(rng.uniform(0, 360, 12), rng.uniform(10, 85, 12))], axis=1)
        use = rng.random(12) < 0.8
        per = dop(u, use, clock_groups(const, "per_constellation"))[0]
        one = dop(u, use, clock_groups(const, "single"))[0]
        assert one <= per + 1e-9
