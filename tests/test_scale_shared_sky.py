"""Satellite directions shared per cell (issue 14, Deliver 5): the compiled loop gives the route
engine's usable counts and PDOP when every point is its own cell, and the 1 km cells of networks
and regions change availability by at most an epoch here; a DSM whose CRS differs only in its
database name is read without warping."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio

from geoloc_studio.forecast.points import forecast_points, sky_inputs
from geoloc_studio.forecast.shared_sky import group_points, shared_sky, usable_and_pdop
from geoloc_studio.forecast.visibility import clock_groups, visible_and_dop
from geoloc_studio.terrain import open_dsm
from scale_fixtures import TLE, X0, Y0, city_dsm, settings


@pytest.fixture(scope="module")
def city(tmp_path_factory):
    return city_dsm(tmp_path_factory.mktemp("city"))


def _points():
    x, y = np.meshgrid(X0 + 150 + 25 * np.arange(9), Y0 + 150 + 25 * np.arange(9))
    return x.ravel(), y.ravel()


@pytest.mark.parametrize("clock_model", ["per_constellation", "single"])
def test_one_cell_per_point_is_the_route_engine(city, clock_model):
    from pyproj import Transformer

    from geoloc_studio.terrain import horizon_masks

    s = settings(clock_model=clock_model, step_s=600)
    sky = sky_inputs(TLE, s)
    x, y = _points()
    with open_dsm([city]) as m:
        dsm = m.read((x.min() - 160, y.min() - 160, x.max() + 160, y.max() + 160))
    z = dsm.sample(x, y) + 1.5
    masks = horizon_masks(dsm, x, y, z, s.azimuth_step_deg, s.max_distance_m)
    lon, lat = Transformer.from_crs(dsm.crs, "EPSG:4326", always_xy=True).transform(x, y)
    const = sky.sat_constellation
    selected = np.isin(const, s.constellations)
    present = list(dict.fromkeys(const.tolist()))
    ref = visible_and_dop(np.asarray(lon), np.asarray(lat), z, sky.sat_ecef_m, const, selected, present,
                          np.nan_to_num(masks.horizon_deg, nan=0.0), s.azimuth_step_deg, s.elevation_cutoff_deg,
                          clock_model=clock_model)
    clock = clock_groups(const, clock_model)
    group = np.arange(x.size)  # every point its own directions
    sky_g = shared_sky(lon, lat, z, group, sky.sat_ecef_m, selected, clock, s.azimuth_step_deg,
                       s.elevation_cutoff_deg)
    usable, pdop = usable_and_pdop(masks.horizon_deg, group, sky_g, int(clock.max()) + 1)
    assert ref.usable.min() < ref.usable.max()  # the buildings hide some satellites somewhere
    np.testing.assert_array_equal(usable, ref.usable)
    finite = np.isfinite(ref.pdop)
    np.testing.assert_array_equal(np.isfinite(pdop), finite)
    np.testing.assert_allclose(pdop[finite], ref.pdop[finite], rtol=1e-4)


def test_shared_cells_change_availability_by_at_most_an_epoch(city):
    s = settings(step_s=600)
    sky = sky_inputs(TLE, s)
    x, y = _points()
    with open_dsm([city]) as m:
        dsm = m.read((x.min() - 160, y.min() - 160, x.max() + 160, y.max() + 160))
    exact = forecast_points(dsm, x, y, s, sky, direction_cell_m=None)
    cpu = {}
    shared = forecast_points(dsm, x, y, s, sky, cpu_s=cpu)
    assert len(set(group_points(x, y).tolist())) == 1  # 200 m of points: one 1 km cell
    epochs = sky.times_utc.size
    assert np.abs(shared.availability - exact.availability).max() <= 1.0 / epochs + 1e-12
    np.testing.assert_array_equal(shared.sky_view_factor, exact.sky_view_factor)
    assert set(cpu) == {"ground", "horizon", "directions", "visibility"} and all(v >= 0 for v in cpu.values())


def test_same_epsg_code_is_read_without_warping(tmp_path, city):
    # pyproj's and GDAL's EPSG databases may name one code differently; that is no reason to warp
    with rasterio.open(city) as ds:
        code = ds.crs.to_authority()
    with open_dsm([city], crs=f"{code[0]}:{code[1]}") as m:
        assert type(m._sources[0]).__name__ == "DatasetReader"
    with open_dsm([city], crs="EPSG:32630") as m:
        assert type(m._sources[0]).__name__ == "WarpedVRT"
