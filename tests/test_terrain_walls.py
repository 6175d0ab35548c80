"""The DSM wall field: signed distances to building outlines, per height level."""

from __future__ import annotations

import math

import numpy as np
from pyproj import CRS
from rasterio.features import rasterize
from rasterio.transform import from_origin
from shapely import affinity
from shapely.geometry import Point, box

from geoloc_studio.terrain.dsm import DsmWindow
from geoloc_studio.terrain.walls import wall_field

X0, Y0 = 530000.0, 181000.0


def _scene(polys_roofs, size_m=200, ground_m=10.0):
    tr = from_origin(X0, Y0 + size_m, 1.0, 1.0)
    roofs = rasterize(((p, r) for p, r in sorted(polys_roofs, key=lambda q: q[1])), out_shape=(size_m, size_m),
                      transform=tr, fill=np.nan, dtype="float32")
    z = np.where(np.isnan(roofs), ground_m, roofs).astype(np.float32)
    crs = CRS.from_epsg(27700)
    return DsmWindow(z, tr, crs), DsmWindow(np.full_like(z, ground_m), tr, crs)


def test_distances_to_an_oblique_building_are_sub_cell_and_signed():
    # a 40 x 30 m block turned 27 deg: its walls cut the 1 m grid obliquely everywhere
    block = affinity.rotate(box(X0 + 80, Y0 + 85, X0 + 120, Y0 + 115), 27.0, origin="centroid")
    dsm, dtm = _scene([(block, 30.0)])
    field = wall_field(dsm, dtm)
    rng = np.random.default_rng(0)
    xy = rng.uniform([X0 + 50, Y0 + 50], [X0 + 150, Y0 + 150], (4000, 2))
    truth = np.array([block.exterior.distance(Point(p)) * (-1 if block.contains(Point(p)) else 1) for p in xy])
    d, grad = field.sample(xy[:, 0], xy[:, 1], np.zeros(len(xy), int))
    near = np.abs(truth) < 3.0
    err = d[near] - truth[near]
    # a 1 m raster knows a wall to half a cell, but the outline is not biased either way
    assert np.percentile(np.abs(err), 95) < 0.6 and abs(np.mean(err)) < 0.06
    # nor shifted: a field off by a fraction of a cell would err one way on each side
    c = np.array(block.centroid.coords[0])
    for side in (xy[near] - c) @ np.array([1.0, 0.0]) > 0, (xy[near] - c) @ np.array([0.0, 1.0]) > 0:
        assert abs(np.mean(err[side])) < 0.08 and abs(np.mean(err[~side])) < 0.08
    assert np.all(np.sign(d[np.abs(truth) > 1.0]) == np.sign(truth[np.abs(truth) > 1.0]))
    # away from corners the gradient is the outward wall normal
    clean = near & (np.abs(truth) > 0.5)
    assert np.median(np.abs(np.linalg.norm(grad[clean], axis=1) - 1.0)) < 0.05


def test_levels_see_the_taller_neighbours_side_wall():
    # a 12 m building abuts a 30 m one: above 12 m the taller one's side wall faces the street
    low = box(X0 + 60, Y0 + 90, X0 + 100, Y0 + 120)
    high = box(X0 + 100, Y0 + 90, X0 + 140, Y0 + 120)
    dsm, dtm = _scene([(low, 22.0), (high, 40.0)])
    field = wall_field(dsm, dtm)
    p = np.array([[X0 + 99.0, Y0 + 105.0]])  # 1 m west of the shared wall, over the low roof
    lev_low, lev_high = field.level_index(np.array([5.0, 20.0]))
    d_low, _ = field.sample(p[:, 0], p[:, 1], np.array([lev_low]))
    d_high, g_high = field.sample(p[:, 0], p[:, 1], np.array([lev_high]))
    assert d_low[0] < -10  # at 5 m the point is deep inside the joined block
    assert math.isclose(d_high[0], 1.0, abs_tol=0.1)  # at 20 m it is 1 m in front of the side wall
    assert g_high[0, 0] < -0.9  # and the wall faces west, along the street
    assert field.level_index(np.array([1.0]))[0] == -1  # below the first level: no walls
