"""The task engine's shortcuts (issue 14, Deliver 5) give the same results as the engine without
them: points given twice (junctions) computed once, and negative horizons traced only where an
adjacent azimuth rises above the cut-off (the only place the interpolated masks can use them)."""

from __future__ import annotations

import numpy as np
import pytest

from geoloc_studio.forecast.points import forecast_points, sky_inputs
from geoloc_studio.terrain import horizon_masks, open_dsm, sky_view_factor
from scale_fixtures import TLE, X0, Y0, city_dsm, settings


@pytest.fixture(scope="module")
def city(tmp_path_factory):
    return city_dsm(tmp_path_factory.mktemp("city"))


def _points():
    x, y = np.meshgrid(X0 + 150 + 20 * np.arange(11), Y0 + 150 + 20 * np.arange(11))
    x, y = x.ravel(), y.ravel()
    # every fifth point again, as the shared end of edges meeting at a junction
    return np.r_[x, x[::5]], np.r_[y, y[::5]]


def _window(city, x, y, pad_m=160.0):
    with open_dsm([city]) as m:
        return m.read((x.min() - pad_m, y.min() - pad_m, x.max() + pad_m, y.max() + pad_m))


def test_negative_horizons_only_where_the_masks_use_them(city):
    x, y = _points()
    dsm = _window(city, x, y)
    z = dsm.sample(x, y) + 1.5
    full = horizon_masks(dsm, x, y, z, 6.0, 150.0)
    cut = horizon_masks(dsm, x, y, z, 6.0, 150.0, needed_above_deg=10.0)
    differ = full.horizon_deg != cut.horizon_deg
    assert differ.any() and (full.horizon_deg < 0).any()  # the shortcut is taken here ...
    assert ((full.horizon_deg < 0) & (cut.horizon_deg < 0)).any()  # ... and not taken beside a high azimuth
    assert (full.horizon_deg[differ] < 0).all() and (cut.horizon_deg[differ] == 0).all()
    high = cut.horizon_deg > 10.0
    beside_high = np.roll(high, 1, axis=1) | np.roll(high, -1, axis=1)
    assert not (differ & beside_high).any()
    np.testing.assert_array_equal(full.covered_m, cut.covered_m)
    np.testing.assert_array_equal(sky_view_factor(full.horizon_deg), sky_view_factor(cut.horizon_deg))
    with pytest.raises(ValueError, match="needed_above_deg"):
        horizon_masks(dsm, x, y, z, 6.0, 150.0, needed_above_deg=-1.0)


@pytest.mark.parametrize("cutoff_deg", [10.0, 0.0])
def test_forecast_points_same_with_and_without_shortcuts(city, cutoff_deg):
    s = settings(elevation_cutoff_deg=cutoff_deg, step_s=600)
    sky = sky_inputs(TLE, s)
    x, y = _points()
    dsm = _window(city, x, y)
    ref = forecast_points(dsm, x, y, s, sky, shortcuts=False)
    fast = forecast_points(dsm, x, y, s, sky)
    a = ref.availability
    assert ((a > 0) & (a < 1)).any() and (a == 1).any()  # partly denied and open points
    for name in ("availability", "min_usable", "mean_usable", "sky_view_factor", "unknown", "ground_m"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
    per_sample = forecast_points(dsm, x, y, s, sky, direction_cell_m=None)  # the route engine's directions
    np.testing.assert_array_equal(per_sample.sky_view_factor, ref.sky_view_factor)
