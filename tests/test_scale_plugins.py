"""Plugin doors (issue 14, Deliver 7): listed from metadata without importing, loaded on use, a
broken plugin reported and skipped; the footprint DSM source, installed on its own."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import rasterio

from geoloc_studio import plugins
from geoloc_studio.cli.main import main
from geoloc_studio.errors import InputError
from geoloc_studio.terrain.sources import dsm_from_source, write_dsm_tif


@pytest.fixture
def fake_dist(tmp_path, monkeypatch):
    """A real installed distribution (a dist-info folder on sys.path) with one working and two broken
    entry points; its module would fail loudly if it were imported by the listing."""
    site = tmp_path / "site"
    info = site / "geoloc_fake_plugin-0.3.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: geoloc-fake-plugin\nVersion: 0.3\n")
    (info / "entry_points.txt").write_text(
        "[geoloc_studio.element_sources]\n"
        "fake3le = geoloc_fake_ok:read\n"
        "[geoloc_studio.dsm_sources]\n"
        "exploding = geoloc_fake_bad:build\n"
        "missing = geoloc_fake_absent:build\n")
    (site / "geoloc_fake_ok.py").write_text(
        "from pathlib import Path\n"
        "def read(path):\n"
        "    return Path(path).read_text().replace('|', '\\n')\n")
    (site / "geoloc_fake_bad.py").write_text("raise RuntimeError('this plugin is broken on import')\n")
    monkeypatch.syspath_prepend(str(site))
    plugins._group.cache_clear()
    plugins._problems.clear()
    yield site
    plugins._group.cache_clear()
    plugins._problems.clear()
    for name in ("geoloc_fake_ok", "geoloc_fake_bad"):
        sys.modules.pop(name, None)


def test_listing_reads_metadata_only(fake_dist):
    listing = plugins.installed()
    assert set(listing) == set(plugins.GROUPS)
    dsm = {p.name: p for p in listing[plugins.DSM_SOURCES]}
    assert {"exploding", "missing", "footprints"} <= set(dsm)
    assert dsm["exploding"].distribution == "geoloc-fake-plugin" and dsm["exploding"].version == "0.3"
    assert "geoloc_fake_bad" not in sys.modules and "geoloc_fake_ok" not in sys.modules
    assert "nmea" in [p.name for p in listing[plugins.ROUTE_IMPORTERS]]


def test_broken_plugins_are_reported_and_skipped(fake_dist):
    assert plugins.load("dsm_sources", "exploding") is None
    assert plugins.load("dsm_sources", "missing") is None
    errors = {p.name: p.error for p in plugins.problems()}
    assert errors["exploding"] == "RuntimeError: this plugin is broken on import"
    assert errors["missing"].startswith("ModuleNotFoundError")
    working = plugins.load_all("dsm_sources")
    assert "footprints" in working and "exploding" not in working
    with pytest.raises(InputError, match=r"no DSM source 'exploding': the plugin is broken \(RuntimeError"):
        dsm_from_source("exploding", fake_dist / "x.gpkg")


def test_element_source_plugin_feeds_the_element_parser(fake_dist, tmp_path):
    from geoloc_studio.project import Project
    from geoloc_studio.satellites import load_elements

    sample = Project.load("sample_projects/urban_canyon")
    lines = sample.resolve(sample.model.inputs.elements[0]).read_text().splitlines()[:6]
    odd = tmp_path / "two.fake3le"
    odd.write_text("|".join(lines))  # the plugin's own "format": 3LE joined by bars
    sats, _ = load_elements([odd])
    assert [s.name for s in sats] == [lines[0].strip(), lines[3].strip()]


def test_plugins_command(fake_dist, capsys):
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "geoloc_studio.dsm_sources: 3" in out and "footprints" in out and "geoloc_dsm_footprints:build_dsm" in out
    assert "(not imported; --check loads them)" in out and "geoloc_fake_bad" not in sys.modules
    assert main(["plugins", "--check"]) == 1
    captured = capsys.readouterr()
    assert "BROKEN: RuntimeError: this plugin is broken on import" in captured.out
    assert "plugin 'exploding' (geoloc-fake-plugin, geoloc_studio.dsm_sources) fails to load" in captured.err


def _footprints(tmp_path):
    """Three buildings in British National Grid: tagged height, levels, nothing; plus a sliver."""
    def square(x, y, s):
        return [[[x, y], [x + s, y], [x + s, y + s], [x, y + s], [x, y]]]
    feats = [({"height": "12.5 m"}, square(530010, 181010, 10)),
             ({"building:levels": "4", "roof:levels": "1"}, square(530030, 181010, 10)),
             ({}, square(530010, 181030, 10)),
             ({"height": "40"}, [[[530050, 181050], [530060, 181050], [530050, 181050]]])]  # no area: skipped
    gj = {"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::27700"}},
          "features": [{"type": "Feature", "properties": p, "geometry": {"type": "Polygon", "coordinates": c}}
                       for p, c in feats]}
    path = tmp_path / "buildings.geojson"
    path.write_text(json.dumps(gj))
    return path


def test_footprint_dsm_through_the_door(tmp_path):
    from rasterio.transform import from_origin

    path = _footprints(tmp_path)
    dsm = dsm_from_source("footprints", path, cell_m=2.0, bounds=(530000, 181000, 530060, 181060), ground_m=5.0)
    assert dsm.z_m.shape == (30, 30) and dsm.crs.to_epsg() == 27700
    assert dsm.transform == from_origin(530000, 181060, 2.0, 2.0)
    assert dsm.sample([530015], [181015])[0] == pytest.approx(5.0 + 12.5)
    assert dsm.sample([530035], [181015])[0] == pytest.approx(5.0 + 5 * 3.0)  # (4 levels + 1 roof level) x 3 m
    assert dsm.sample([530015], [181035])[0] == pytest.approx(5.0 + 6.0)  # default height
    assert dsm.sample([530045], [181045])[0] == pytest.approx(5.0)  # open ground
    assert np.count_nonzero(dsm.z_m > 5.0) == 3 * 25  # three 10 m squares of 2 m cells
    write_dsm_tif(tmp_path / "dsm.tif", dsm)
    with rasterio.open(tmp_path / "dsm.tif") as ds:
        assert ds.read(1).tobytes() == dsm.z_m.tobytes() and ds.crs.to_epsg() == 27700


def test_footprint_console_script_reprojects_and_reports(tmp_path):
    path = _footprints(tmp_path)
    exe = [sys.executable, "-c", "import sys, geoloc_dsm_footprints as g; sys.exit(g.main())"]
    out = subprocess.run([*exe, str(path), "-o", str(tmp_path / "utm.tif"), "--crs", "EPSG:32630", "--cell-m", "1",
                          "--pad-m", "5"], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert "3 footprints: 1 with height, 1 from levels, 1 default; skipped 1 without a valid polygon" in out.stdout
    with rasterio.open(tmp_path / "utm.tif") as ds:
        z = ds.read(1)
        assert ds.crs.to_epsg() == 32630 and z.max() == pytest.approx(15.0) and (z == 12.5).sum() > 80
    bad = subprocess.run([*exe, str(tmp_path / "nope.gpkg"), "-o", str(tmp_path / "x.tif")], capture_output=True,
                         text=True, check=False)
    assert bad.returncode == 1 and "nope.gpkg: footprint file not found" in bad.stderr
