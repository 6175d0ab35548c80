import numpy as np
import pytest
from rasterio.transform import from_origin

from geoloc_studio.errors import InputError
from geoloc_studio.terrain import open_dsm, robust_ground_m
from terrain_fixtures import X0, Y0, write_tif


def test_two_tiles_read_as_one_window(tmp_path):
    z = np.arange(200 * 300, dtype=np.float32).reshape(200, 300)
    west = write_tif(tmp_path / "w.tif", z[:, :150], from_origin(X0, Y0 + 200, 1, 1))
    east = write_tif(tmp_path / "e.tif", z[:, 150:], from_origin(X0 + 150, Y0 + 200, 1, 1))
    with open_dsm([west, east]) as m:
        assert m.bounds == (X0, Y0, X0 + 300, Y0 + 200)
        win = m.read((X0 + 100, Y0 + 50, X0 + 220, Y0 + 120))
    assert win.z_m.shape == (70, 120)
    np.testing.assert_array_equal(win.z_m, z[80:150, 100:220])
    assert win.sample([X0 + 150.5], [Y0 + 100.5])[0] == z[99, 150]


def test_window_beyond_the_tiles_is_nan_and_nodata_is_nan(tmp_path):
    z = np.full((100, 100), 5.0, np.float32)
    z[10, 10] = np.nan
    path = write_tif(tmp_path / "t.tif", z, from_origin(X0, Y0 + 100, 1, 1))
    with open_dsm(path) as m:
        win = m.read((X0 - 20, Y0, X0 + 50, Y0 + 100))
    assert np.isnan(win.z_m[:, :20]).all()
    assert np.isnan(win.z_m[10, 30])
    assert np.nanmax(win.z_m) == 5.0


def test_tile_in_another_crs_is_warped(tmp_path):
    z = np.full((100, 100), 7.0, np.float32)
    a = write_tif(tmp_path / "a.tif", z, from_origin(X0, Y0 + 100, 1, 1))
    with open_dsm(a, crs="EPSG:32630") as m:
        assert m.crs.to_epsg() == 32630
        b = m.bounds
        win = m.read(((b[0] + b[2]) / 2 - 10, (b[1] + b[3]) / 2 - 10, (b[0] + b[2]) / 2 + 10, (b[1] + b[3]) / 2 + 10))
    assert np.nanmin(win.z_m) == pytest.approx(7.0)


def test_bad_inputs_name_the_file(tmp_path):
    with pytest.raises(InputError, match=r"missing\.tif: DSM tile not found"):
        open_dsm(tmp_path / "missing.tif")
    junk = tmp_path / "junk.tif"
    junk.write_bytes(b"not a tiff")
    with pytest.raises(InputError, match=r"junk\.tif: not a readable raster"):
        open_dsm(junk)
    geo = write_tif(tmp_path / "geo.tif", np.zeros((10, 10), np.float32), from_origin(-0.1, 51.5, 1e-4, 1e-4),
                    crs="EPSG:4326")
    with pytest.raises(InputError, match=r"geo\.tif: DSM CRS .* is not projected"):
        open_dsm(geo)


def test_robust_ground_ignores_a_tree_and_a_car_over_the_road(tmp_path):
    z = np.full((60, 60), 12.0, np.float32)
    z[25:35, 28:33] = 18.0  # a tree crown / footbridge 5 m wide over the antenna point
    z[31:33, 20:24] = 13.5  # a car
    path = write_tif(tmp_path / "t.tif", z, from_origin(X0, Y0 + 60, 1, 1))
    with open_dsm(path) as m:
        win = m.read((X0, Y0, X0 + 60, Y0 + 60))
    g = robust_ground_m(win, [X0 + 30.5, X0 + 1.0, X0 - 30.0], [Y0 + 30.5, Y0 + 1.0, Y0 + 30.0])
    assert g[0] == pytest.approx(12.0)
    assert g[1] == pytest.approx(12.0)  # at the raster corner: part of the disc is outside
    assert np.isnan(g[2])
