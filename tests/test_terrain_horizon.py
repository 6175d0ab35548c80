import numpy as np
import pytest
from pyproj import Geod, Transformer
from rasterio.transform import from_origin

from geoloc_studio.terrain import (
    DsmWindow,
    curvature_drop_m,
    grid_convergence_deg,
    horizon_masks,
    sky_view_factor,
    unknown_rays,
)
from geoloc_studio.terrain.reference import cell_block_horizon_deg, march_horizon_deg, polygon_horizon_deg
from terrain_fixtures import CRS_BNG, X0, Y0, block_city


def flat(size=400, ground=10.0):
    return np.full((size, size), ground, np.float32), from_origin(X0, Y0 + size, 1.0, 1.0)


def test_wall_gives_atan_of_height_over_distance():
    z, tr = flat()
    z[:, 300:] = 40.0  # a wall whose face is the grid line x = X0 + 300
    dsm = DsmWindow(z, tr, CRS_BNG)
    x, y, z0 = X0 + 200.0, Y0 + 200.0, 11.5
    hm = horizon_masks(dsm, [x], [y], z0, azimuth_step_deg=2.0, max_distance_m=500.0, convergence_deg=0.0)
    east = hm.horizon_deg[0, 45]  # azimuth 90
    d = 100.0
    assert hm.azimuths_deg[45] == 90.0
    # the ray enters the wall cell at exactly d: the block's entry distance scores it
    assert east == pytest.approx(np.degrees(np.arctan((40.0 - z0 - curvature_drop_m(d)) / d)), abs=1e-9)
    # at 60 deg off the wall normal the face is at d / cos(60)
    az60 = hm.horizon_deg[0, np.flatnonzero(hm.azimuths_deg == 30.0)[0]]
    d60 = d / np.cos(np.radians(60.0))
    assert az60 == pytest.approx(np.degrees(np.arctan((40.0 - z0 - curvature_drop_m(d60)) / d60)), abs=0.05)
    # looking away from the wall: flat ground seen to the raster edge / max distance
    west = hm.horizon_deg[0, 135]
    assert west < 0 and west > -1.0


def test_curvature_lowers_a_distant_wall():
    z, tr = flat(size=1200)
    z[:, 1100:] = 60.0
    dsm = DsmWindow(z, tr, CRS_BNG)
    hm = horizon_masks(dsm, [X0 + 601.0], [Y0 + 600.0], 11.5, 2.0, 600.0, convergence_deg=0.0)
    d = 499.0
    expected = np.degrees(np.arctan((60.0 - 11.5 - d * d / (2 * 6371000.0)) / d))
    assert hm.horizon_deg[0, 45] == pytest.approx(expected, abs=1e-9)
    assert expected < np.degrees(np.arctan((60.0 - 11.5) / d)) - 0.002


def test_close_to_the_exact_polygons_and_never_worse_than_the_naive_march():
    dsm, polys, roofs, pts = block_city()
    hm = horizon_masks(dsm, pts[:, 0], pts[:, 1], 11.5, 2.0, 500.0)
    rings = [np.asarray(p.exterior.coords[:-1]) for p in polys]
    exact, naive = [], []
    for (x, y), conv in zip(pts, hm.convergence_deg):
        naive.append(march_horizon_deg(dsm, x, y, 11.5, hm.azimuths_deg, conv, 500.0, 0.5))
        exact.append(polygon_horizon_deg(rings, roofs, x, y, 11.5, hm.azimuths_deg, conv, 500.0, floor_z_m=10.0))
    exact, naive = map(np.array, (exact, naive))
    # every nearest-cell march sample lies in a crossed cell: the block horizon is never below it
    assert (hm.horizon_deg >= naive - 1e-9).all()
    err = np.abs(hm.horizon_deg - exact)
    naive_err = np.abs(naive - exact)
    assert np.median(err) < 0.1
    assert np.percentile(err, 95) < 2.0
    assert np.median(err) <= np.median(naive_err) + 1e-9
    assert np.percentile(err, 95) <= np.percentile(naive_err, 95) + 1e-9


SCENES = ["spikes", "spikes-and-hole", "cone", "antenna-above-most"]


@pytest.mark.parametrize("scene", SCENES)
def test_equal_to_brute_force_over_every_crossed_cell(scene):
    """The traversal (with its block jumps and early stop) scores exactly the cells a brute-force
    slab intersection of the ray with every cell finds, and stops at the same nodata cell.

    On the cone seen from its apex every far cell's tangent is about 0.3 (within 3 %), so the
    winner can be any block along the ray and a block jumped on a wrong bound (e.g. its exit
    instead of its entry distance) changes the answer."""
    rng = np.random.default_rng(SCENES.index(scene))
    size = 160
    z0 = 45.0 if scene == "antenna-above-most" else 13.0  # then most rays have a negative horizon
    if scene == "cone":
        r = np.hypot(*np.meshgrid(np.arange(size) + 0.5 - 80.0, np.arange(size) + 0.5 - 80.0))
        z = (z0 + 0.3 * (r - 0.75) * (1.0 + rng.uniform(-0.03, 0.03, r.shape))).astype(np.float32)
        xs, ys = X0 + 80.0 + rng.uniform(-0.5, 0.5, 4), Y0 + 80.0 + rng.uniform(-0.5, 0.5, 4)
    else:
        z = (10.0 + rng.gamma(0.3, 8.0, (size, size))).astype(np.float32)  # mostly low, a few tall spikes
        z[rng.integers(0, size, 40), rng.integers(0, size, 40)] = 60.0
        if scene == "spikes-and-hole":
            z[100:130, 20:70] = np.nan  # a nodata hole some rays run into
        # antennas on a 64-cell block corner, an 8-cell block edge, and anywhere
        xs, ys = X0 + np.r_[64.0, 72.0, rng.uniform(40, 120, 2)], Y0 + np.r_[96.0, 100.3, rng.uniform(40, 120, 2)]
    dsm = DsmWindow(z, from_origin(X0, Y0 + size, 1.0, 1.0), CRS_BNG)
    conv = rng.uniform(-2, 2, 4)
    for x, y, c in zip(xs, ys, conv):
        for max_d in (60.0, 300.0):
            hm = horizon_masks(dsm, [x], [y], z0, 2.0, max_d, convergence_deg=c)
            ref_h, ref_cov = cell_block_horizon_deg(dsm, x, y, z0, hm.azimuths_deg[::9], c, max_d)
            np.testing.assert_allclose(hm.horizon_deg[0, ::9], ref_h, rtol=0, atol=1e-9)
            np.testing.assert_allclose(hm.covered_m[0, ::9], ref_cov, rtol=0, atol=1e-9)
    if scene == "spikes-and-hole":
        assert (hm.covered_m < 300).any()
    if scene == "antenna-above-most":
        assert (hm.horizon_deg < 0).mean() > 0.5 and (hm.horizon_deg > 0).any()


def test_grid_convergence_on_british_national_grid():
    to_bng = Transformer.from_crs(4326, 27700, always_xy=True)
    lon, lat = -0.1276, 51.5072
    x, y = to_bng.transform(lon, lat)
    conv = grid_convergence_deg("EPSG:27700", [x], [y])[0]
    lon2, lat2, _ = Geod(ellps="WGS84").fwd(lon, lat, 0.0, 1000.0)  # 1 km true north
    x2, y2 = to_bng.transform(lon2, lat2)
    grid_bearing_of_true_north = np.degrees(np.arctan2(x2 - x, y2 - y))
    assert conv == pytest.approx(1.466, abs=0.01)
    assert grid_bearing_of_true_north == pytest.approx(-conv, abs=0.01)


def test_true_north_post_is_seen_at_azimuth_zero():
    """A post placed 150 m true north (geodesic from WGS84) shows up at azimuth 0, not at -1.5 deg."""
    to_bng = Transformer.from_crs(4326, 27700, always_xy=True)
    to_geo = Transformer.from_crs(27700, 4326, always_xy=True)
    z, tr = flat()
    x, y = X0 + 200.5, Y0 + 100.5
    lon, lat = to_geo.transform(x, y)
    lon2, lat2, _ = Geod(ellps="WGS84").fwd(lon, lat, 0.0, 150.0)
    px, py = to_bng.transform(lon2, lat2)
    r, c = int(Y0 + 400 - py), int(px - X0)
    z[r, c] = 60.0
    dsm = DsmWindow(z, tr, CRS_BNG)
    hm = horizon_masks(dsm, [x], [y], 11.5, azimuth_step_deg=0.5, max_distance_m=300.0)
    peak = hm.azimuths_deg[np.argmax(hm.horizon_deg[0])]
    assert peak in (0.0, 0.5, 359.5)
    naive_grid = horizon_masks(dsm, [x], [y], 11.5, azimuth_step_deg=0.5, max_distance_m=300.0, convergence_deg=0.0)
    # ignoring convergence puts it at its grid bearing, about -1.5 deg
    assert hm.azimuths_deg[np.argmax(naive_grid.horizon_deg[0])] == pytest.approx(358.5, abs=0.5)


def test_rays_leaving_the_dsm_report_coverage_and_are_flagged():
    z, tr = flat(size=300)
    z[:, :40] = np.nan  # nodata strip on the west
    z[250:, :] = 45.0  # a tall block to the south (inside)
    dsm = DsmWindow(z, tr, CRS_BNG)
    x, y = X0 + 100.5, Y0 + 150.5
    hm = horizon_masks(dsm, [x, X0 - 50.0], [y, y], [11.5, 11.5], 2.0, 500.0, convergence_deg=0.0)
    cov = hm.covered_m[0]
    assert cov[np.flatnonzero(hm.azimuths_deg == 270.0)[0]] == pytest.approx(60.5 - 0.25, abs=0.3)  # to x = X0 + 40
    assert cov[np.flatnonzero(hm.azimuths_deg == 90.0)[0]] == pytest.approx(199.5, abs=0.3)  # raster edge
    assert cov.max() < 500.0
    assert np.isnan(hm.horizon_deg[1]).all() and (hm.covered_m[1] == 0).all()  # point outside the DSM
    unknown = unknown_rays(hm, np.array([11.5, 11.5]), top_m=45.0, elevation_cutoff_deg=10.0)
    assert unknown[1].all()
    west = np.flatnonzero(hm.azimuths_deg == 270.0)[0]
    assert unknown[0, west]  # 60 m covered: a 45 m building beyond would stand at ~29 deg
    assert not unknown[0, np.flatnonzero(hm.azimuths_deg == 180.0)[0]]  # the block already hides more


def test_sky_view_factor():
    assert sky_view_factor(np.zeros((1, 180)))[0] == pytest.approx(1.0)
    assert sky_view_factor(np.full((1, 180), 45.0))[0] == pytest.approx(0.5)
    assert sky_view_factor(np.full((1, 180), -3.0))[0] == pytest.approx(1.0)


def test_chunking_progress_and_cancel():
    import threading

    from geoloc_studio.errors import CancelledError

    dsm, _, _, pts = block_city(seed=2, n_buildings=60)
    seen = []
    a = horizon_masks(dsm, pts[:, 0], pts[:, 1], 11.5, progress=lambda f, m: seen.append(f), chunk_rays=500)
    b = horizon_masks(dsm, pts[:, 0], pts[:, 1], 11.5)
    np.testing.assert_array_equal(a.horizon_deg, b.horizon_deg)
    assert seen[-1] == 1.0 and len(seen) > 3
    stop = threading.Event()
    stop.set()
    with pytest.raises(CancelledError):
        horizon_masks(dsm, pts[:, 0], pts[:, 1], 11.5, cancel=stop)
