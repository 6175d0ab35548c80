"""Track-to-route matching on curved routes, and the per-segment coverage table of a project."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drives_fixtures import T0_NS, jpeg
from geoloc_studio.drives.coverage import project_coverage
from geoloc_studio.route.geometry import project_onto_route

X0, Y0 = 530000.0, 180000.0


def _route(radius_m=60.0):
    """80 m straight north, a quarter circle to the east, 80 m straight east (polyline, 1 deg steps)."""
    straight1 = np.stack([np.zeros(9), np.linspace(0, 80, 9)], 1)
    ang = np.radians(np.arange(1, 91))
    arc = np.stack([radius_m * (1 - np.cos(ang)), 80 + radius_m * np.sin(ang)], 1)
    straight2 = np.stack([radius_m + np.linspace(10, 80, 8), np.full(8, 80 + radius_m)], 1)
    return np.concatenate([straight1, arc, straight2]) + np.array([X0, Y0])


def _point_at(s, lat, radius_m=60.0):
    """Exact position at chainage ``s`` (on the true curve) and offset ``lat`` (+ right of travel)."""
    arc_len = radius_m * np.pi / 2
    if s <= 80:
        p, t = np.array([0, s]), np.array([0, 1.0])
    elif s <= 80 + arc_len:
        a = (s - 80) / radius_m
        p, t = np.array([radius_m * (1 - np.cos(a)), 80 + radius_m * np.sin(a)]), np.array([np.sin(a), np.cos(a)])
    else:
        p, t = np.array([radius_m + (s - 80 - arc_len), 80 + radius_m]), np.array([1.0, 0])
    n = np.array([t[1], -t[0]])
    return p + n * lat + [X0, Y0]


def test_match_on_curved_route():
    route = _route()
    # off the centreline, projecting onto 1-degree chords instead of the arc shifts the foot
    # by up to lateral x half the chord angle (3 m x 0.0087 = 0.026 m)
    s_true = np.array([5.0, 60.0, 100.0, 150.0, 170.0, 230.0])
    lat_true = np.array([1.5, -2.0, 3.0, -1.0, 0.5, -3.5])
    pts = np.array([_point_at(s, lat) for s, lat in zip(s_true, lat_true)])
    m = project_onto_route(pts, route)
    assert m.chainage_m == pytest.approx(s_true, abs=0.03)
    assert m.lateral_m == pytest.approx(lat_true, abs=0.02)
    assert m.distance_m == pytest.approx(np.abs(lat_true), abs=0.02)


def _write_project(tmp_path, route):
    (tmp_path / "route.geojson").write_text(json.dumps({
        "type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::27700"}},
        "features": [{"type": "Feature", "properties": {},
                      "geometry": {"type": "LineString", "coordinates": route.tolist()}}]}))
    (tmp_path / "project.toml").write_text(
        'schema_version = 1\nname = "cov"\ncrs = "EPSG:27700"\n\n[inputs]\ndsm = ["dsm.tif"]\n'
        'elements = ["tle.txt"]\n\n[inputs.route]\npath = "route.geojson"\n\n'
        '[[segments]]\nid = "seg-001"\nstart_m = 90.0\nend_m = 150.0\nmode = "visual"\nsource = "manual"\n\n'
        '[[segments]]\nid = "seg-002"\nstart_m = 200.0\nend_m = 230.0\nmode = "visual"\nsource = "manual"\n')


def test_project_coverage(tmp_path):
    from pyproj import Transformer

    from geoloc_studio.cli.main import main
    from geoloc_studio.drives.write import DriveWriter
    from geoloc_studio.project import Project

    route = _route()
    _write_project(tmp_path, route)
    to_ll = Transformer.from_crs("EPSG:27700", "EPSG:4326", always_xy=True).transform
    # 10 m/s along the curved route, 1.6 m left of it; GNSS lost from 95 m to 145 m;
    # frames only from 72 m to 168 m (segment 1 plus most of a 20 m margin each side)
    path = tmp_path / "drive.mcap"
    n_frames = 0
    with DriveWriter(path, "ros2") as w:
        for k in range(250):
            s = k * 1.0
            t = T0_NS + k * 100_000_000
            x, y = _point_at(s, -1.6)
            lon, lat = to_ll(x, y)
            denied = 95 <= s <= 145
            w.navsat_fix(t, float("nan") if denied else lat, float("nan") if denied else lon, 50.0,
                         -1 if denied else 2, [0.0] * 9 if denied else [4e-4, 0, 0, 0, 4e-4, 0, 0, 0, 1e-3])
            if 72 <= s <= 168:
                w.compressed_image(t, jpeg(k, 16, 12))
                n_frames += 1
    assert main(["drive", "add", str(tmp_path), str(path), "--name", "test_drive"]) == 0
    project = Project.load(tmp_path)
    (d,) = project.model.inputs.drives
    assert d.name == "test_drive" and d.path == "drive.mcap" and d.topics["gnss"] == "/gnss/fix"
    rows = {r.segment_id: r for r in project_coverage(project, margin_m=20.0)}
    assert rows["seg-001"].frames == n_frames == 97  # interpolated through the outage
    assert rows["seg-001"].covered and rows["seg-001"].covered_share >= 0.99  # ends 2 m from the last frame
    assert rows["seg-002"].frames == 0 and not rows["seg-002"].covered
    narrow = {r.segment_id: r for r in project_coverage(project, margin_m=40.0)}
    assert narrow["seg-001"].frames == 97 and not narrow["seg-001"].covered
    assert narrow["seg-001"].covered_share == pytest.approx((97 + 4) / 141, abs=0.02)
    assert (tmp_path / "cache" / "drives" / "test_drive.json").exists()
