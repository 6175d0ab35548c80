"""The bundled sample projects: generators are deterministic, rasters match their vector
geometry, routes keep to the streets, committed files open."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rasterio
import shapely

from geoloc_samples import bilbao, city
from geoloc_samples import urban_canyon as uc
from geoloc_studio.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
UC = ROOT / "sample_projects" / "urban_canyon"
BIL = ROOT / "sample_projects" / "bilbao"
BILBAO_DATA = Path("/work/shared/data/dsm")  # the source rasters, where this machine has them


@pytest.fixture(scope="module")
def uc_city() -> uc.City:
    return uc.build_city()


def _small_grid() -> uc.Grid:
    # 240 x 200 m over canyon-1's west end, square-1 and part of the west district.
    x0, y0 = uc.ORIGIN_XY_M
    return uc.Grid(x0 + 820, y0 + 960, 240, 200)


def test_generator_is_deterministic(uc_city, tmp_path):
    again = uc.build_city()
    assert len(again.buildings) == len(uc_city.buildings)
    assert all(a.polygon.equals_exact(b.polygon, 0.0) and a.roof_m == b.roof_m for a, b in zip(again.buildings, uc_city.buildings))
    np.testing.assert_array_equal(again.trees, uc_city.trees)
    np.testing.assert_array_equal(again.route_xy_m, uc_city.route_xy_m)
    dsm1, dtm1 = uc.rasterise(uc_city, _small_grid())
    dsm2, dtm2 = uc.rasterise(again, _small_grid())
    np.testing.assert_array_equal(dsm1, dsm2)
    np.testing.assert_array_equal(dtm1, dtm2)
    other = uc.build_city(seed=uc.SEED + 1)
    assert [b.height_m for b in other.buildings[:50]] != [b.height_m for b in uc_city.buildings[:50]]


def test_generate_writes_a_loadable_project(tmp_path):
    from geoloc_studio.project import Project

    out = tmp_path / "uc"
    uc.generate(out, grid=_small_grid(), tle_dir=UC / "tle")  # the committed element sets
    first = (out / "dsm.tif").read_bytes()
    uc.generate(out, grid=_small_grid())
    assert (out / "dsm.tif").read_bytes() == first
    project = Project.load(out)
    assert project.model.crs == "EPSG:27700"
    assert [Path(p).name for p in project.model.inputs.elements] == list(uc.TLE_FILES)
    assert all(project.resolve(p).is_file() for p in project.model.inputs.elements)
    assert (out / "tle" / "SOURCES.md").is_file()
    with rasterio.open(out / "dsm.tif") as src:
        assert (src.width, src.height) == (240, 200)

    # Regenerating keeps the drives and segments other tools added to the project file.
    text = (out / "project.toml").read_text()
    text = text.replace("[forecast]", '[[inputs.drives]]\nname = "mapping"\npath = "drives/mapping.mcap"\n\n[forecast]')
    text += '\n[[segments]]\nid = "seg-001"\nstart_m = 900.0\nend_m = 1250.0\nmode = "visual"\nsource = "manual"\n'
    (out / "project.toml").write_text(text)
    uc.generate(out, grid=_small_grid())
    again = Project.load(out)
    assert [d.name for d in again.model.inputs.drives] == ["mapping"]
    assert [(g.id, g.source) for g in again.model.segments] == [("seg-001", "manual")]


def test_committed_rasters_open_and_are_compressed():
    for folder, crs in ((UC, "EPSG:27700"), (BIL, "EPSG:25830")):
        for name in ("dsm.tif", "dtm.tif"):
            path = folder / name
            assert path.stat().st_size < 10_000_000, path
            with rasterio.open(path) as src:
                assert src.crs.to_string() == crs
                assert src.dtypes == ("float32",)
                assert src.nodata == -9999.0
                assert src.compression.name.lower() == "deflate"
                assert src.block_shapes == [(256, 256)]
    with rasterio.open(UC / "dsm.tif") as src:
        assert src.res == (1.0, 1.0)
        assert (src.bounds.left, src.bounds.bottom) == uc.ORIGIN_XY_M
        assert src.width == src.height == uc.SIZE_M


def test_committed_urban_canyon_matches_its_generator(uc_city):
    feats = json.loads((UC / "buildings.geojson").read_text())["features"]
    assert len(feats) == len(uc_city.buildings)
    route = json.loads((UC / "route.geojson").read_text())["features"][0]["geometry"]["coordinates"]
    np.testing.assert_allclose(np.asarray(route), uc_city.route_xy_m)


def test_building_heights_and_loader():
    blds = city.load_buildings(UC / "buildings.geojson")
    heights = np.array([f["properties"]["height_m"] for f in json.loads((UC / "buildings.geojson").read_text())["features"]])
    np.testing.assert_allclose([b.height_m for b in blds], heights, atol=0.011)
    assert len(blds) > 3000
    assert heights.min() >= 6.0 and heights.max() <= 80.0
    assert (heights >= 50).sum() > 50  # the canyon walls
    props = json.loads((UC / "buildings.geojson").read_text())["features"][0]["properties"]
    assert props["roof_m"] == pytest.approx(props["ground_m"] + props["height_m"], abs=0.011)
    ground, roof = uc.ground_elevation_m(0, 0), blds[0]
    assert 5.0 < float(ground) < 30.0 and roof.xy_m.shape[1] == 2


def test_loader_rejects_bad_files(tmp_path):
    missing = tmp_path / "nope.geojson"
    with pytest.raises(InputError, match=r"nope\.geojson"):
        city.load_buildings(missing)
    bad = tmp_path / "bad.geojson"
    bad.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"ground_m": 10.0},
         "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [5, 0], [5, 5], [0, 0]]]}}]}))
    with pytest.raises(InputError, match=r"bad.geojson: feature 0"):
        city.load_buildings(bad)


def _read_at(path: Path, xy: np.ndarray) -> np.ndarray:
    with rasterio.open(path) as src:
        return np.array([v[0] for v in src.sample([tuple(p) for p in xy])], dtype=np.float64)


def test_dsm_is_ground_plus_buildings_plus_trees(uc_city):
    rng = np.random.default_rng(7)
    picks = rng.choice(len(uc_city.buildings), 300, replace=False)
    inside, roofs = [], []
    for i in picks:
        b = uc_city.buildings[i]
        core = b.polygon.buffer(-0.8)
        if core.is_empty:
            continue
        p = core.representative_point()
        # snap to the cell centre so the sample is the cell whose centre is inside
        inside.append((np.floor(p.x) + 0.5, np.floor(p.y) + 0.5))
        roofs.append(b.roof_m)
    inside = np.asarray(inside)
    ok = np.array([uc_city.buildings[i].polygon.buffer(-0.1).contains(shapely.Point(p)) for i, p in zip(picks, inside)])
    np.testing.assert_allclose(_read_at(UC / "dsm.tif", inside[ok]), np.asarray(roofs)[ok], atol=1 / 64)

    # Open ground far from buildings and trees: DSM == DTM == the ground function.
    union = shapely.union_all([b.polygon for b in uc_city.buildings])
    tree_discs = shapely.union_all([shapely.Point(x, y).buffer(r) for x, y, _, r in uc_city.trees])
    x0, y0 = uc.ORIGIN_XY_M
    pts = np.floor(rng.uniform([x0, y0], [x0 + uc.SIZE_M, y0 + uc.SIZE_M], size=(3000, 2))) + 0.5
    obstacles = shapely.union_all([union, tree_discs])
    shapely.prepare(obstacles)
    free = ~shapely.dwithin(obstacles, shapely.points(pts), 1.0)
    pts = pts[free]
    assert len(pts) > 300
    dsm, dtm = _read_at(UC / "dsm.tif", pts), _read_at(UC / "dtm.tif", pts)
    ground = uc.ground_elevation_m(pts[:, 0] - x0, pts[:, 1] - y0)
    np.testing.assert_allclose(dsm, dtm, atol=1e-6)
    np.testing.assert_allclose(dtm, ground, atol=1 / 128 + 1e-6)

    # Tree crowns: DSM = ground + canopy at the tree centres.
    centres = np.floor(uc_city.trees[:, :2]) + 0.5
    expect = uc.ground_elevation_m(centres[:, 0] - x0, centres[:, 1] - y0) + uc.tree_canopy_m(centres[:, 0], centres[:, 1], uc_city.trees)
    np.testing.assert_allclose(_read_at(UC / "dsm.tif", centres), expect, atol=1 / 128 + 1e-6)
    assert (expect - uc.ground_elevation_m(centres[:, 0] - x0, centres[:, 1] - y0)).min() > 5.0
    ground_range = uc.ground_elevation_m(np.array([0.0, uc.SIZE_M]), np.array([0.0, uc.SIZE_M]))
    assert 3.0 < ground_range[1] - ground_range[0] < 15.0  # gently sloping, DTM vs DSM matters


def test_urban_canyon_route_keeps_off_buildings(uc_city):
    line = shapely.LineString(uc_city.route_xy_m)
    assert 2800 < line.length < 3400
    s = np.arange(0.0, line.length, 1.0)
    pts = shapely.line_interpolate_point(line, s)
    tree = shapely.STRtree([b.polygon for b in uc_city.buildings])
    _, d = tree.query_nearest(pts, return_distance=True, all_matches=False)
    assert d.min() >= 5.9  # a 3 m QA lane offset still leaves ~3 m to the walls
    # the DSM covers the route buffered by the forecast's 500 m
    x0, y0 = uc.ORIGIN_XY_M
    minx, miny, maxx, maxy = line.buffer(500).bounds
    assert minx >= x0 and miny >= y0 and maxx <= x0 + uc.SIZE_M and maxy <= y0 + uc.SIZE_M


def test_urban_canyon_canyons_are_deep(uc_city):
    tree = shapely.STRtree([b.polygon for b in uc_city.buildings])
    canyons = [(leg, s0, s1) for leg, s0, s1 in uc.leg_chainages(uc_city) if leg.kind == "canyon"]
    assert len(canyons) == 3
    for leg, s0, s1 in canyons:
        assert 150 <= s1 - s0 <= 420
        wall = shapely.LineString([leg.start, leg.end]).buffer(leg.half_width_m + 3, cap_style="flat")
        near = tree.query(wall, predicate="intersects")
        heights = np.array([uc_city.buildings[i].height_m for i in near])
        assert len(heights) >= 8 and heights.min() >= 35.0, leg.name
        assert 10.0 <= 2 * leg.half_width_m <= 14.0


def _bilbao_building_mask():
    with rasterio.open(BIL / "dsm.tif") as a, rasterio.open(BIL / "dtm.tif") as b:
        ndsm = np.round(a.read(1).astype(np.float64) - b.read(1)).astype(np.int16)
        return bilbao.Rasters(dsm=None, dtm=None, ndsm=ndsm, transform=a.transform, crs=a.crs)


def test_bilbao_route_runs_in_street_corridors():
    r = _bilbao_building_mask()
    xy = np.asarray(json.loads((BIL / "route.geojson").read_text())["features"][0]["geometry"]["coordinates"])
    s, pts = bilbao.route_samples(xy, 1.0)
    assert 2000 < s[-1] < 4000
    clear = bilbao.building_clearance(r, pts)
    assert (clear > 0).all()
    assert np.mean(clear >= 2.0) > 0.99 and clear.min() > 1.5
    rows, cols = rasterio.transform.rowcol(r.transform, pts[:, 0], pts[:, 1])
    assert (r.ndsm[rows, cols] == 0).all()
    # narrow lanes and a wide street are both on the route
    assert np.mean(clear < 5.0) > 0.05 and np.mean(clear > 10.0) > 0.3


def test_bilbao_sources_attributed():
    text = (BIL / "SOURCES.md").read_text()
    assert "PNOA-LiDAR" in text and "CC BY 4.0" in text and "UMEP-dev/umep-rust" in text
    assert (BIL / "tle" / "SOURCES.md").is_file()


@pytest.mark.skipif(not (BILBAO_DATA / bilbao.NDSM_NAME).is_file(), reason="shared Bilbao rasters not on this machine")
def test_bilbao_committed_dsm_is_dem_plus_ndsm():
    r = bilbao.compose(BILBAO_DATA)
    with rasterio.open(BIL / "dsm.tif") as src:
        np.testing.assert_array_equal(src.read(1), r.dsm)
    np.testing.assert_allclose(r.dsm, r.dtm + r.ndsm, atol=1e-4)
    assert (r.dtm.min(), r.dtm.max()) == pytest.approx((-2.0, 103.0), abs=1.0)


def test_bilbao_compose_names_missing_file(tmp_path):
    with pytest.raises(InputError, match="source raster not found"):
        bilbao.compose(tmp_path)


def test_street_project_writer_gives_a_loadable_project(tmp_path):
    """The one writer of the mapping tests' and docs/qa_street_project.py's project files."""
    from datetime import UTC, datetime

    from geoloc_samples.street_project import write_street_project
    from geoloc_studio.project import Project

    write_street_project(tmp_path, name="berlin_street", crs="EPSG:25833", route_xy_m=[[391000.0, 5819000.0],
                                                                                       [391170.0, 5819000.0]],
                         segment={"id": "seg-a", "start_m": 55.0, "end_m": 115.0, "source": "manual"},
                         elements=["tle/a.txt", "tle/b.txt"], description='a "quoted" description',
                         forecast={"max_distance_m": 100.0, "start_utc": datetime(2022, 2, 4, 6, tzinfo=UTC),
                                   "step_s": 600})
    m = Project.load(tmp_path).model
    assert (m.name, m.crs, m.description) == ("berlin_street", "EPSG:25833", 'a "quoted" description')
    assert [d.name for d in m.inputs.drives] == ["mapping", "qa"] and m.inputs.elements == ["tle/a.txt", "tle/b.txt"]
    assert m.forecast.max_distance_m == 100.0 and m.forecast.step_s == 600
    assert m.forecast.start_utc == datetime(2022, 2, 4, 6, tzinfo=UTC)
    (seg,) = m.segments
    assert (seg.id, seg.start_m, seg.end_m, seg.mode, seg.source) == ("seg-a", 55.0, 115.0, "visual", "manual")
    route = json.loads((tmp_path / "route.geojson").read_text())
    assert route["features"][0]["geometry"]["coordinates"][1] == [391170.0, 5819000.0]
    assert "25833" in route["crs"]["properties"]["name"]
