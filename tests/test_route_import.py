"""Route import from every supported format, in any CRS, and resampling by chainage."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pyproj import CRS, Transformer

from geoloc_studio.errors import InputError
from geoloc_studio.route import read_route, resample

BNG = CRS.from_epsg(27700)
# An L-shaped street in central London: 300 m east, then 200 m north (BNG metres).
CORNER_BNG = np.array([[531000.0, 180500.0], [531300.0, 180500.0], [531300.0, 180700.0]])
TO_WGS = Transformer.from_crs(BNG, 4326, always_xy=True)


def wgs(xy):
    lon, lat = TO_WGS.transform(xy[:, 0], xy[:, 1])
    return np.column_stack([lon, lat])


def gpx_text(lonlat, kind: str) -> str:
    pts = "".join(f'<{kind}pt lat="{lat:.9f}" lon="{lon:.9f}"/>' for lon, lat in lonlat)
    body = f"<trk><trkseg>{pts}</trkseg></trk>" if kind == "trk" else f"<rte>{pts}</rte>"
    return (
        '<?xml version="1.0"?><gpx version="1.1" creator="test" xmlns="http://www.topografix.com/GPX/1/1">'
        f"{body}</gpx>"
    )


def kml_text(lonlat) -> str:
    coords = " ".join(f"{lon:.9f},{lat:.9f},0" for lon, lat in lonlat)
    return (
        '<?xml version="1.0"?><kml xmlns="http://www.opengis.net/kml/2.2"><Document><Placemark>'
        f"<LineString><coordinates>{coords}</coordinates></LineString></Placemark></Document></kml>"
    )


def write_vector(path, geoms, crs, driver):
    import geopandas as gpd

    gpd.GeoDataFrame({"name": [f"part{i}" for i in range(len(geoms))]}, geometry=geoms, crs=crs).to_file(
        path, driver=driver
    )


@pytest.fixture(params=["geojson", "gpx_track", "gpx_route", "kml", "gpkg", "shp", "csv_xy", "csv_lonlat"])
def route_file(request, tmp_path):
    from shapely import LineString

    kind = request.param
    if kind == "geojson":
        path = tmp_path / "r.geojson"
        path.write_text(json.dumps({"type": "FeatureCollection", "features": [{
            "type": "Feature", "properties": {},
            "geometry": {"type": "LineString", "coordinates": wgs(CORNER_BNG).tolist()}}]}))
    elif kind.startswith("gpx"):
        path = tmp_path / "r.gpx"
        path.write_text(gpx_text(wgs(CORNER_BNG), "trk" if kind == "gpx_track" else "rte"))
    elif kind == "kml":
        path = tmp_path / "r.kml"
        path.write_text(kml_text(wgs(CORNER_BNG)))
    elif kind == "gpkg":
        path = tmp_path / "r.gpkg"
        write_vector(path, [LineString(CORNER_BNG)], "EPSG:27700", "GPKG")
    elif kind == "shp":
        # A Shapefile in UTM 30N, to exercise reprojection between two projected CRSs.
        path = tmp_path / "r.shp"
        tr = Transformer.from_crs(BNG, 32630, always_xy=True)
        x, y = tr.transform(CORNER_BNG[:, 0], CORNER_BNG[:, 1])
        write_vector(path, [LineString(np.column_stack([x, y]))], "EPSG:32630", "ESRI Shapefile")
    elif kind == "csv_xy":
        path = tmp_path / "r.csv"
        path.write_text("x,y\n" + "".join(f"{x},{y}\n" for x, y in CORNER_BNG))
    else:
        path = tmp_path / "r.csv"
        path.write_text("Lat,Lon\n" + "".join(f"{lat:.10f},{lon:.10f}\n" for lon, lat in wgs(CORNER_BNG)))
    return path


def test_every_format_gives_the_same_route(route_file):
    line = read_route(route_file, crs="EPSG:27700")
    assert line.crs == BNG
    assert line.xy_m.shape == (3, 2)
    # 9 decimal degrees are ~0.1 mm; the UTM round trip is sub-millimetre.
    np.testing.assert_allclose(line.xy_m, CORNER_BNG, atol=2e-3)
    assert line.length_m == pytest.approx(500.0, abs=5e-3)


def test_default_crs_is_utm_for_geographic_input(tmp_path):
    path = tmp_path / "r.gpx"
    path.write_text(gpx_text(wgs(CORNER_BNG), "trk"))
    line = read_route(path)
    assert line.crs.to_epsg() == 32630  # London, lon ~ -0.1: UTM zone 30N
    # Lengths differ by the two projections' scale factors: BNG ~0.99960, UTM 30N ~0.99975 here.
    assert line.length_m == pytest.approx(500.0, rel=1e-3)


def test_multipart_lines_are_joined_in_order_and_turned(tmp_path):
    from shapely import LineString, MultiLineString

    a = CORNER_BNG[:2]
    b = CORNER_BNG[1:][::-1]  # second part drawn backwards
    path = tmp_path / "multi.gpkg"
    write_vector(path, [MultiLineString([LineString(a[::-1]), LineString(b)])], "EPSG:27700", "GPKG")
    line = read_route(path)
    # The first part is turned too so that it ends where the second begins.
    np.testing.assert_allclose(line.xy_m, CORNER_BNG)  # the shared corner vertex appears once
    assert len(line.joins_m) == 1 and line.joins_m[0][1] == pytest.approx(0.0)


def test_a_join_across_a_gap_is_kept_and_check_warns_of_it(tmp_path, capsys):
    # Joined end to end, a gap between two parts became a silent straight stretch of the route.
    from shapely import LineString, MultiLineString

    from geoloc_studio.project import Project
    from geoloc_studio.project.checks import _check_route

    a, b = CORNER_BNG[:2], CORNER_BNG[1:] + np.array([0.0, 40.0])  # the second part starts 40 m off
    path = tmp_path / "gap.gpkg"
    write_vector(path, [MultiLineString([LineString(a), LineString(b)])], "EPSG:27700", "GPKG")
    line = read_route(path)
    (at_m, gap_m), = line.joins_m
    assert gap_m == pytest.approx(40.0) and at_m == pytest.approx(np.hypot(*(a[1] - a[0])))
    project = tmp_path / "p"
    project.mkdir()
    (project / "project.toml").write_text(
        'schema_version = 1\nname = "p"\ncrs = "EPSG:27700"\n[inputs]\ndsm = ["d.tif"]\nelements = ["e.txt"]\n'
        f'[inputs.route]\npath = "{path.as_posix()}"\n')
    findings = []
    _check_route(Project.load(project), findings)
    warned = [f for f in findings if f.level == "warning"]
    assert len(warned) == 1 and "the widest 40 m at chainage" in warned[0].message


def test_duplicate_and_zero_length_vertices_are_dropped(tmp_path):
    xy = np.array([CORNER_BNG[0], CORNER_BNG[0], CORNER_BNG[1], CORNER_BNG[1] + 1e-5, CORNER_BNG[2], CORNER_BNG[2]])
    path = tmp_path / "dups.csv"
    path.write_text("x,y\n" + "".join(f"{x},{y}\n" for x, y in xy))
    line = read_route(path, crs="EPSG:27700")
    assert len(line.xy_m) == 3


def test_resample_spacing_chainage_and_heading():
    from geoloc_studio.route.route import RouteLine

    line = RouteLine(CORNER_BNG, BNG, source=None)
    s = resample(line, 5.0)
    assert len(s) == 101  # 0, 5, ..., 500
    assert s.chainage_m[-1] == pytest.approx(500.0)
    np.testing.assert_allclose(np.diff(s.chainage_m), 5.0)
    np.testing.assert_allclose(np.hypot(np.diff(s.x_m), np.diff(s.y_m))[:59], 5.0)
    np.testing.assert_allclose([s.x_m[60], s.y_m[60]], [531300.0, 180500.0])
    # Heading is from TRUE north: due grid east is 90 deg plus the grid convergence
    # (grid north points 1.5 deg east of true north at lon -0.12).
    assert s.heading_deg[0] == pytest.approx(91.5, abs=0.2)
    assert s.heading_deg[-1] == pytest.approx(1.5, abs=0.2)
    lon, lat = TO_WGS.transform(531000.0, 180500.0)
    assert (s.lon_deg[0], s.lat_deg[0]) == pytest.approx((lon, lat))


def test_resample_end_not_on_spacing():
    from geoloc_studio.route.route import RouteLine

    s = resample(RouteLine(np.array([[0.0, 0.0], [0.0, 12.0]]), BNG, None), 5.0)
    np.testing.assert_allclose(s.chainage_m, [0, 5, 10, 12])


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("r.csv", "a,b\n1,2\n", "CSV needs 'x,y' (in the working CRS) or 'lon,lat' columns"),
        ("r.csv", "x,y\n1,2\nfoo,3\n", "r.csv:3: 'foo', '3' is not a pair of numbers"),
        ("r.geojson", "{not json", "GDAL cannot open it as a vector file"),
        ("r.gpx", '<?xml version="1.0"?><gpx version="1.1" xmlns="http://www.topografix.com/GPX/1/1"></gpx>',
         "has no tracks or routes"),
        ("r.csv", "x,y\n1,2\n1,2\n", "fewer than two distinct vertices"),
    ],
)
def test_bad_route_files_name_the_file_and_problem(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(InputError) as exc:
        read_route(path, crs="EPSG:27700")
    assert message in str(exc.value)
    assert str(path.name) in str(exc.value)


def test_missing_file_and_point_layer(tmp_path):
    with pytest.raises(InputError, match="route file not found"):
        read_route(tmp_path / "nope.geojson")
    from shapely import Point

    path = tmp_path / "pts.gpkg"
    write_vector(path, [Point(0, 0)], "EPSG:27700", "GPKG")
    with pytest.raises(InputError, match="holds no line geometry"):
        read_route(path)


def test_heading_is_true_not_grid_far_from_central_meridian():
    from geoloc_studio.route.route import RouteLine

    # Due grid-north line near Land's End (lon -5.7, BNG central meridian is -2): grid north lies 2.8 deg west of true north.
    line = RouteLine(np.array([[140000.0, 25000.0], [140000.0, 26000.0]]), BNG, None)
    s = resample(line, 100.0)
    lon, lat = s.lon_deg[0], s.lat_deg[0]
    expected = math.degrees(math.atan(math.tan(math.radians(lon + 2.0)) * math.sin(math.radians(lat))))
    assert (s.heading_deg[0] - 360.0 if s.heading_deg[0] > 180 else s.heading_deg[0]) == pytest.approx(expected, abs=0.05)
