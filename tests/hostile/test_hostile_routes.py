"""Hostile route files: NaN vertices, impossible lon/lat, projected numbers in a crs-less GeoJSON, junk."""

from __future__ import annotations

import json

import pytest
from hostile_kit import X0, Y0, assert_refused, case, cases, make_world, needs_tle, run, with_toml

pytestmark = needs_tle


def geojson(coords, crs=True) -> str:
    doc = {"type": "FeatureCollection",
           "features": [{"type": "Feature", "properties": {}, "geometry": {"type": "LineString", "coordinates": coords}}]}
    if crs:
        doc["crs"] = {"type": "name", "properties": {"name": "EPSG:27700"}}
    return json.dumps(doc)


ROUTES = [
    ("nan-vertex.csv", f"x,y\n{X0},{Y0 + 200}\nnan,{Y0 + 200}\n{X0 + 200},{Y0 + 200}\n", "route.csv:3", "not a finite"),
    ("inf-vertex.csv", f"x,y\n{X0},{Y0 + 200}\n{X0 + 200},inf\n", ":3", "not a finite"),
    ("lat95.csv", "lon,lat\n-0.1,51.5\n-0.1,95\n", ":3", "not a longitude/latitude"),
    ("words.csv", f"x,y\n{X0},{Y0}\nnorth,{Y0}\n", ":3", "not a pair of numbers"),
    ("no-header.csv", "", "route.csv", "needs 'x,y'"),
    ("one-vertex.csv", f"x,y\n{X0},{Y0 + 200}\n", "route.csv", "fewer than two distinct vertices"),
    ("repeated.csv", f"x,y\n{X0},{Y0 + 200}\n{X0},{Y0 + 200}\n", "route.csv", "fewer than two distinct vertices"),
    ("binary.csv", "\x00\x01\x02", "route.csv", "route.csv"),
    ("projected-no-crs.geojson", geojson([[X0, Y0 + 200], [X0 + 200, Y0 + 200]], crs=False), "route.geojson",
     "WGS84 lon/lat (RFC 7946), but these look like projected"),
    ("nan.geojson", geojson([[X0, Y0 + 200], [float("nan"), Y0 + 200]]).replace("NaN", "NaN"), "route.geojson",
     "route.geojson"),
    ("points-only.geojson", json.dumps({"type": "FeatureCollection", "features": []}), "route.geojson", "route.geojson"),
    ("not-json.geojson", "{ this is not json", "route.geojson", "route.geojson"),
]


@pytest.mark.parametrize(("name", "text", "where", "words"), cases("routes", ROUTES))
def test_bad_route_is_reported_with_file_and_line(tmp_path, capsys, name, text, where, words):
    suffix = name.rsplit(".", 1)[1]
    w = make_world(tmp_path, with_toml('path = "route.csv"', f'path = "route.{suffix}"'))
    (w.project / f"route.{suffix}").write_text(text)
    w.freeze()
    assert_refused(run(capsys, "check", w.project), 1, where, words)
    assert_refused(run(capsys, "forecast", w.project, "--no-cache"), 1, where, words)
    w.assert_untouched()


@pytest.mark.parametrize("name", cases("routes", ["folder.csv", "missing.csv"]))
def test_route_that_is_a_folder_or_missing(tmp_path, capsys, name):
    w = make_world(tmp_path, with_toml('path = "route.csv"', f'path = "{name}"'))
    if name == "folder.csv":
        (w.project / name).mkdir()
    w.freeze()
    assert_refused(run(capsys, "check", w.project), 1, name)
    assert_refused(run(capsys, "forecast", w.project), 1, name)
    w.assert_untouched()


@case("routes")
def test_foreign_file_as_route_is_not_echoed(tmp_path, capsys):
    w = make_world(tmp_path, with_toml('path = "route.csv"', f'path = "{tmp_path}/victim/passwd.csv"'))
    (w.victim / "passwd.csv").write_text("root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1::/usr/sbin:/bin/false\n")
    w.freeze()
    text = assert_refused(run(capsys, "check", w.project), 1, "passwd.csv", "no usable header line")
    assert "root:x" not in text and "daemon" not in text
    w.assert_untouched()
