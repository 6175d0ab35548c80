"""Every export format on a real small project (forecast, drive, map pack, QA report) in two CRSs,
read back with the libraries GIS and HD-map users read them with: pyogrio/geopandas, sqlite3,
lanelet2, open3d, json/ElementTree/csv."""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import sqlite3
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml
from pyproj import Transformer

from export_fixtures import SETS, facade_points, forecast, make_project, write_pack, write_qa_report
from geoloc_studio.cli.main import main
from geoloc_studio.export import ExportContext, export_project
from geoloc_studio.export.mapframe import MapFrame, utm_zone
from geoloc_studio.mapping.mappack import read_tile_metadata
from geoloc_studio.project import Project

pytestmark = pytest.mark.skipif(not SETS, reason="shared element sets not present")

SITES = {
    "bng": ("EPSG:27700", 530000.0, 181000.0, 47.0),  # London, British National Grid (transverse Mercator, OSGB36)
    "lv95": ("EPSG:2056", 2683000.0, 1248000.0, 49.5),  # Zurich, Swiss LV95 (oblique Mercator, CH1903+)
}


@pytest.fixture(scope="module", params=sorted(SITES))
def site(request, tmp_path_factory):
    crs, x0, y0, geoid = SITES[request.param]
    root = tmp_path_factory.mktemp(request.param) / "proj"
    make_project(root, crs, x0, y0, geoid, tag=request.param)
    project = forecast(root)
    visual = [s for s in project.model.segments if s.mode == "visual"]
    assert len(visual) == 1, "the canyon should be the one denied segment"
    seg = visual[0]
    manifest = write_pack(project, seg.id, x0, y0)
    write_qa_report(project, {seg.id: "ready"})
    return {"root": root, "project": project, "crs": crs, "x0": x0, "y0": y0, "geoid": geoid, "seg": seg,
            "manifest": manifest, "out": tmp_path_factory.mktemp(request.param + "-out")}


def export(site, fmt, name, *extra) -> Path:
    dest = site["out"] / name
    assert main(["export", str(site["root"]), "--format", fmt, "-o", str(dest), *extra]) == 0
    return dest


def route_length(site) -> float:
    return ExportContext(Project.load(site["root"])).route_length_m


# -- GeoPackage --------------------------------------------------------------------------------
def test_gpkg_layers_crs_fields_and_styles(site):
    import pyogrio

    path = export(site, "gpkg", "modes.gpkg")
    layers = {name for name, _ in pyogrio.list_layers(path)}
    assert {"route_modes", "samples", "map_coverage", "drives", "layer_styles"} <= layers
    for layer in ("route_modes", "samples", "map_coverage", "drives"):
        assert pyogrio.read_info(path, layer=layer)["crs"] == site["crs"]

    modes = pyogrio.read_dataframe(path, layer="route_modes")
    seg = site["seg"]
    assert list(modes["mode"]).count("visual") == 1
    row = modes[modes["mode"] == "visual"].iloc[0]
    assert (row["id"], row["kind"], row["map_pack"], row["map_pack_status"], row["qa_verdict"]) == \
        (seg.id, "segment", f"maps/{seg.id}", "verified", "ready")
    assert row["availability"] < 0.95 <= modes[modes["mode"] == "gnss"]["availability"].min()
    # the lines tile the route: lengths add up, each starts where the previous ended
    assert modes.geometry.length.sum() == pytest.approx(route_length(site), abs=0.01)
    assert modes["start_m"].iloc[0] == 0 and np.allclose(modes["start_m"].iloc[1:], modes["end_m"].iloc[:-1])
    x0, y0 = site["x0"], site["y0"]
    start = np.asarray(row.geometry.coords)[0]
    assert start == pytest.approx([x0 + seg.start_m, y0], abs=0.01)

    samples = pyogrio.read_dataframe(path, layer="samples")
    f = ExportContext(Project.load(site["root"])).forecast
    assert len(samples) == f.n_samples
    inside = samples[(samples["chainage_m"] > seg.start_m + 15) & (samples["chainage_m"] < seg.end_m - 15)]
    assert (inside["mode"] == "visual").all() and inside["sky_view_factor"].max() < 0.5
    assert samples["usable_min"].min() >= 0 and samples["availability"].between(0, 1).all()

    cov = pyogrio.read_dataframe(path, layer="map_coverage")
    assert list(cov["segment"]) == [seg.id] and cov["keyframes"].iloc[0] == site["manifest"]["counts"]["keyframes"]
    from shapely import Point

    assert cov.geometry.iloc[0].contains(Point(x0 + (seg.start_m + min(seg.end_m, 300)) / 2, y0 - 1.5))

    drives = pyogrio.read_dataframe(path, layer="drives")
    assert set(drives["status_name"]) == {"GBAS/RTK", "fix"}
    bad = drives[drives["status_name"] == "fix"].geometry.iloc[0]
    xs = np.asarray(bad.coords)[:, 0] - x0
    assert xs.min() >= 120 and xs.max() <= 220  # the degraded run lies in the canyon

    con = sqlite3.connect(path)
    rows = con.execute("SELECT f_table_name, useAsDefault, styleQML FROM layer_styles").fetchall()
    registered = con.execute("SELECT data_type FROM gpkg_contents WHERE table_name='layer_styles'").fetchone()
    con.close()
    assert registered == ("attributes",)
    assert {r[0] for r in rows} == {"route_modes", "samples", "map_coverage", "drives"} and all(r[1] == 1 for r in rows)
    qml = ET.fromstring({r[0]: r[2] for r in rows}["route_modes"].split("\n", 1)[1])
    renderer = qml.find("renderer-v2")
    assert renderer.get("type") == "categorizedSymbol" and renderer.get("attr") == "mode"
    colour = {}
    for cat in renderer.iter("category"):
        sym = next(s for s in renderer.iter("symbol") if s.get("name") == cat.get("symbol"))
        colour[cat.get("value")] = next(o.get("value") for o in sym.iter("Option") if o.get("name") == "line_color")
    assert colour == {"gnss": "26,150,65,255", "visual": "215,25,28,255"}


# -- GeoJSON, KML, CSV --------------------------------------------------------------------------
def test_geojson_is_rfc7946_wgs84(site, capsys):
    assert main(["export", str(site["root"]), "--format", "geojson", "-o", "-"]) == 0
    fc = json.loads(capsys.readouterr().out)
    assert fc["type"] == "FeatureCollection" and "crs" not in fc
    lines = [f for f in fc["features"] if f["properties"]["layer"] == "route_modes"]
    to_wgs = Transformer.from_crs(site["crs"], "EPSG:4326", always_xy=True)
    lon, lat = to_wgs.transform(site["x0"], site["y0"])
    assert lines[0]["geometry"]["coordinates"][0] == pytest.approx([lon, lat], abs=1e-7)
    poly = next(f for f in fc["features"] if f["properties"]["layer"] == "map_coverage")
    ring = np.array(poly["geometry"]["coordinates"][0][0])
    signed = np.sum(ring[:-1, 0] * ring[1:, 1] - ring[1:, 0] * ring[:-1, 1]) / 2
    assert signed > 0  # RFC 7946 3.1.6: exterior rings counter-clockwise


def test_kml_styled_lines(site):
    path = export(site, "kml", "modes.kml")
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    doc = ET.parse(path).getroot()
    styles = {s.get("id"): s.find("k:LineStyle/k:color", ns).text for s in doc.iter(f"{{{ns['k']}}}Style")}
    assert styles["mode-gnss"] == "ff41961a" and styles["mode-visual"] == "ff1c19d7"  # aabbggrr
    marks = doc.findall(".//k:Folder[k:name='route_modes']/k:Placemark", ns)
    seg = site["seg"]
    visual = [m for m in marks if m.find("k:styleUrl", ns).text == "#mode-visual"]
    assert len(visual) == 1 and seg.id in visual[0].find("k:name", ns).text
    data = {d.get("name"): d.find("k:value", ns).text for d in visual[0].iter(f"{{{ns['k']}}}Data")}
    assert data["qa_verdict"] == "ready" and float(data["start_m"]) == pytest.approx(seg.start_m)


def test_csv_rows_cover_the_route(site):
    path = export(site, "csv", "modes.csv")
    rows = list(csv.DictReader(io.StringIO(path.read_text())))
    assert float(rows[0]["start_m"]) == 0 and float(rows[-1]["end_m"]) == pytest.approx(route_length(site), abs=0.01)
    for a, b in itertools.pairwise(rows):
        assert a["end_m"] == b["start_m"]
    assert [r["mode"] for r in rows].count("visual") == 1
    assert float(rows[0]["start_x_m"]) == pytest.approx(site["x0"])


# -- Lanelet2 and the Autoware folder -----------------------------------------------------------
def _origin(folder: Path) -> dict:
    return yaml.safe_load((folder / "map_projector_info.yaml").read_text())


def test_autoware_folder_loads_in_lanelet2_with_local_xy_right(site):
    import lanelet2
    from lanelet2.io import Origin
    from lanelet2.projection import UtmProjector
    from shapely import Point, Polygon

    folder = export(site, "autoware", "aw")
    info = _origin(folder)
    assert info["projector_type"] == "LocalCartesianUTM" and info["vertical_datum"] == "WGS84"
    lat0, lon0 = info["map_origin"]["latitude"], info["map_origin"]["longitude"]
    lmap, errors = lanelet2.io.loadRobust(str(folder / "lanelet2_map.osm"), UtmProjector(Origin(lat0, lon0)))
    assert not errors
    ctx = ExportContext(Project.load(site["root"]))
    assert len(lmap.polygonLayer) == len(ctx.stretches)
    # local_x/local_y are exactly what Lanelet2's (and Autoware's) LocalCartesianUTM projector computes
    worst = max(max(abs(p.x - float(p.attributes["local_x"])), abs(p.y - float(p.attributes["local_y"])))
                for poly in lmap.polygonLayer for p in poly)
    assert worst < 1e-3
    # ... which is the project position re-projected by PROJ into the UTM zone, minus the origin
    zone = utm_zone(lat0, lon0)
    utm = Transformer.from_crs(site["crs"], f"+proj=utm +zone={zone} +datum=WGS84", always_xy=True)
    ox, oy = Transformer.from_crs("EPSG:4326", f"+proj=utm +zone={zone} +datum=WGS84", always_xy=True).transform(lon0, lat0)
    vertex = ctx.route_xy_m
    along = ctx.route_vertex_m
    for st in ctx.stretches:
        polys = [p for p in lmap.polygonLayer if p.attributes["geoloc:stretch"] == st.id]
        assert len(polys) == 1
        poly = polys[0]
        assert (poly.attributes["type"], poly.attributes["area"]) == ("pose_estimator_specify", "yes")
        assert poly.attributes["subtype"] == ("yabloc" if st.mode == "visual" else "eagleye")
        shape = Polygon([(p.x, p.y) for p in poly])
        assert shape.area == pytest.approx(st.length_m * 20.0, rel=0.03)  # 10 m either side
        mid = (st.start_m + st.end_m) / 2
        mx, my = utm.transform(np.interp(mid, along, vertex[:, 0]), np.interp(mid, along, vertex[:, 1]))
        assert shape.contains(Point(mx - ox, my - oy))
        heights = [p.z for p in poly]
        assert np.allclose(heights, 40.0 + site["geoid"], atol=0.05)  # DSM ground + geoid: ellipsoidal


def test_autoware_pointcloud_in_the_map_frame(site):
    import open3d as o3d

    folder = site["out"] / "aw"
    if not folder.exists():
        folder = export(site, "autoware", "aw")
    info = _origin(folder)
    res_x, res_y, tiles = read_tile_metadata(folder / "pointcloud_map_metadata.yaml")
    assert res_x == res_y == 20.0
    assert sorted(tiles) == sorted(p.name for p in (folder / "pointcloud_map").glob("*.pcd"))
    pts = []
    for name, (xmin, ymin) in tiles.items():
        cloud = o3d.io.read_point_cloud(str(folder / "pointcloud_map" / name))
        xyz = np.asarray(cloud.points)
        assert cloud.has_colors() and len(xyz)
        assert (xyz[:, 0] >= xmin - 1e-3).all() and (xyz[:, 0] < xmin + 20 + 1e-3).all()
        assert (xyz[:, 1] >= ymin - 1e-3).all() and (xyz[:, 1] < ymin + 20 + 1e-3).all()
        pts.append(xyz)
    pts = np.concatenate(pts)
    seg = site["seg"]
    truth = facade_points(site["x0"], site["y0"], seg.start_m, seg.end_m)
    assert len(pts) == len(truth) == site["manifest"]["counts"]["points"]
    lat0, lon0 = info["map_origin"]["latitude"], info["map_origin"]["longitude"]
    utm = f"+proj=utm +zone={utm_zone(lat0, lon0)} +datum=WGS84"
    ox, oy = Transformer.from_crs("EPSG:4326", utm, always_xy=True).transform(lon0, lat0)
    tx, ty = Transformer.from_crs(site["crs"], utm, always_xy=True).transform(truth[:, 0], truth[:, 1])
    expect = np.column_stack([np.asarray(tx) - ox, np.asarray(ty) - oy, truth[:, 2] + site["geoid"]])
    order = np.lexsort(pts.T[::-1])
    eorder = np.lexsort(expect.T[::-1])
    assert np.abs(pts[order] - expect[eorder]).max() < 0.01


@pytest.mark.parametrize("projector", ["TransverseMercator", "Local"])
def test_autoware_other_projectors(site, projector):
    folder = export(site, "autoware", f"aw-{projector}", "--projector", projector)
    info = _origin(folder)
    assert info["projector_type"] == projector
    osm = ET.parse(folder / "lanelet2_map.osm").getroot()
    node = osm.find("node")
    tags = {t.get("k"): float(t.get("v")) for t in node.findall("tag")}
    lon, lat = float(node.get("lon")), float(node.get("lat"))
    if projector == "Local":
        x, y = Transformer.from_crs("EPSG:4326", site["crs"], always_xy=True).transform(lon, lat)
        ctx = ExportContext(Project.load(site["root"]))
        frame = MapFrame.for_project(ctx, "Local")
        # lat/lon -> project CRS crosses the datum shift back: ~1 mm round-trip for CH1903+
        assert (tags["local_x"], tags["local_y"]) == pytest.approx((x - frame.offset_xy_m[0], y - frame.offset_xy_m[1]),
                                                                    abs=5e-3)
        assert tags["ele"] == pytest.approx(40.0, abs=0.05)
    else:
        lon0, lat0 = info["map_origin"]["longitude"], info["map_origin"]["latitude"]
        tm = Transformer.from_crs("EPSG:4326", f"+proj=tmerc +lon_0={lon0} +k=0.9996 +datum=WGS84", always_xy=True)
        x, y = tm.transform(lon, lat)
        _, y0 = tm.transform(lon0, lat0)
        assert (tags["local_x"], tags["local_y"]) == pytest.approx((x, y - y0), abs=1e-3)
        assert info["scale_factor"] == 0.9996


def test_lanelet2_file_matches_the_autoware_one(site):
    path = export(site, "lanelet2", "modes.osm")
    folder = site["out"] / "aw"
    if not folder.exists():
        folder = export(site, "autoware", "aw")
    assert path.read_text() == (folder / "lanelet2_map.osm").read_text()


def test_southern_hemisphere_and_norway_zones():
    assert utm_zone(-37.8, 144.96) == 55  # Melbourne
    assert utm_zone(60.39, 5.32) == 32  # Bergen: zone 32V is widened west
    assert utm_zone(78.2, 15.6) == 33  # Longyearbyen: Svalbard's odd zones


def test_export_api_reports_what_it_wrote(site):
    project = Project.load(site["root"])
    result = export_project(project, "csv", site["out"] / "api.csv")
    assert result.lines and result.lines[0].startswith("CSV: ")
    assert not result.warnings  # forecast, pack and QA report are all there


def test_geoid_and_heights_are_consistent(site):
    """ele of the areas and z of the points share one vertical datum (ellipsoidal)."""
    folder = site["out"] / "aw"
    if not folder.exists():
        folder = export(site, "autoware", "aw")
    osm = ET.parse(folder / "lanelet2_map.osm").getroot()
    eles = [float(t.get("v")) for t in osm.iter("tag") if t.get("k") == "ele"]
    assert math.isclose(np.median(eles), 40.0 + site["geoid"], abs_tol=0.05)
