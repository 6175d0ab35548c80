"""Sky rays from the real forecast and the DSM surface mesh, in two CRSs."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio
from pyproj import Geod, Transformer

from geoloc_studio.forecast.pipeline import run_forecast
from geoloc_studio.project import Project
from geoloc_studio.viewer.scene import build_scene
from geoloc_studio.viewer.sky import RAY_LENGTH_M, sky_rays
from geoloc_studio.viewer.surface import MAX_SIDE, grid_mesh, surface_mesh, window_for
from viewer_fixtures import GROUND_M, write_project


@pytest.fixture(scope="module", params=["EPSG:27700", "EPSG:32756"])
def project(request, tmp_path_factory):
    root = write_project(tmp_path_factory.mktemp(request.param.replace(":", "")), request.param, with_pack=False)
    return Project.load(root)


def test_rays_point_at_the_satellites_true_azimuth_and_elevation(project):
    forecast = run_forecast(project)
    scene = build_scene(project, forecast=forecast)
    assert scene.packs == [] and scene.route is not None  # no packs: still a route (and sky, below)
    rays = sky_rays(forecast, 100.0, 3, scene.origin_m)
    assert rays.chainage_m == 100.0 and rays.epoch_utc == forecast.times_utc[3]
    assert len(rays.ends) >= 10 and (rays.el_deg > rays.cutoff_deg).all()
    # the forecast's own counts at that sample and epoch
    i = forecast.sample_at(100.0)
    assert rays.usable.sum() == forecast.usable[i, 3]
    assert (~rays.usable).sum() == forecast.blocked[i, 3]
    # in a street canyon running east, some satellites are blocked and some are not
    assert rays.usable.any() and (~rays.usable).any()
    # Independent check: convert both ends to lon/lat and measure the ray's true azimuth on the ellipsoid.
    to_geo = Transformer.from_crs(project.model.crs, "EPSG:4326", always_xy=True)
    a = rays.antenna.astype(np.float64) + scene.origin_m
    e = rays.ends.astype(np.float64) + scene.origin_m
    lon0, lat0 = to_geo.transform(a[0], a[1])
    lon1, lat1 = to_geo.transform(e[:, 0], e[:, 1])
    fwd, _, _ = Geod(ellps="WGS84").inv(np.full(len(e), lon0), np.full(len(e), lat0), lon1, lat1)
    d_az = (np.mod(fwd, 360) - rays.az_deg + 180) % 360 - 180
    assert np.abs(d_az).max() < 0.2  # grid convergence applied (it is ~1 deg here)
    horiz = np.hypot(e[:, 0] - a[0], e[:, 1] - a[1])
    el = np.degrees(np.arctan2(e[:, 2] - a[2], horiz))
    assert np.allclose(el, rays.el_deg, atol=0.01)
    assert np.allclose(np.linalg.norm(e - a, axis=1), RAY_LENGTH_M, atol=1e-3)
    # the mask ring is the forecast's horizon at that sample
    ring_el = np.degrees(np.arctan2(rays.ring[:-1, 2] - rays.antenna[2],
                                    np.hypot(*(rays.ring[:-1, :2] - rays.antenna[:2]).T)))
    assert np.allclose(ring_el, np.clip(np.nan_to_num(forecast.horizon_deg[i]), 0, 90), atol=0.01)
    assert ring_el.max() > 30  # the canyon walls


def test_surface_mesh_keeps_roofs_and_splits_buildings(project):
    scene = build_scene(project)
    xy = scene.route.points[:, :2].astype(np.float64) + scene.origin_m[:2]
    mesh = surface_mesh(project, window_for(xy), scene.origin_m)
    assert len(mesh.vertices) <= MAX_SIDE**2 and mesh.vertices.dtype == np.float32
    assert mesh.ground_source == "dtm" and mesh.building.any() and (~mesh.building).any()
    with rasterio.open(project.root / "dsm.tif") as ds:
        top = float(ds.read(1).max())
    z = mesh.vertices[:, 2].astype(np.float64) + scene.origin_m[2]
    assert z.max() == pytest.approx(top, abs=1e-3)  # block maxima: no roof is lost by decimation
    assert np.allclose(mesh.bare_vertices[:, 2].astype(np.float64) + scene.origin_m[2], GROUND_M, atol=1e-3)
    assert mesh.faces.max() < len(mesh.vertices) and mesh.faces.dtype == np.int32


def test_grid_mesh_winding_faces_up_and_skips_nodata():
    z = np.array([[1.0, 1.0, 1.0], [1.0, np.nan, 1.0], [1.0, 1.0, 1.0]], np.float32)
    verts, faces = grid_mesh(z, 100.0, 200.0, 2.0, np.array([100.0, 200.0, 0.0]))
    assert len(faces) == 0  # every 2x2 block touches the nodata cell
    verts, faces = grid_mesh(np.ones((2, 2), np.float32), 100.0, 200.0, 2.0, np.array([100.0, 200.0, 0.0]))
    assert np.allclose(verts[0], [1.0, -1.0, 1.0])  # cell centres, y down the rows
    v = verts[faces]
    normal_z = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])[:, 2]
    assert (normal_z > 0).all()


def test_an_epoch_outside_the_forecast_window_is_an_error_not_the_nearest_epoch(project):
    from geoloc_studio.errors import InputError
    from geoloc_studio.viewer.sky import epoch_index

    forecast = run_forecast(project)
    times = forecast.times_utc.astype("datetime64[s]")
    assert epoch_index(forecast, str(times[3]) + "Z") == 3
    step = times[1] - times[0]
    # half a step past the last epoch still means the last one; a day later is another day
    assert epoch_index(forecast, str(times[-1] + step // 2) + "Z") == len(times) - 1
    with pytest.raises(InputError, match="outside the forecast window"):
        epoch_index(forecast, str(times[-1] + np.timedelta64(1, "D")) + "Z")
    with pytest.raises(InputError, match="outside the forecast window"):
        epoch_index(forecast, str(times[0] - step) + "Z")
