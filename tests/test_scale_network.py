"""forecast-network (issue 14, Deliver 1): edges split at junctions, each forecast with the route
rules on a real LocalCluster; GeoPackage with QGIS styles and JSON."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pyogrio
import pytest

from geoloc_studio.cli.main import main
from geoloc_studio.errors import InputError
from geoloc_studio.forecast.network import DRIVABLE, edge_rules, forecast_network, read_network
from scale_fixtures import TLE, city_dsm, network_geojson, settings


def test_edges_split_at_shared_vertices(tmp_path):
    net = read_network(network_geojson(tmp_path))
    assert net.crs.to_epsg() == 27700
    lengths = sorted(round(e.length_m, 3) for e in net.edges)
    # the cross gives four 100 m arms, the spur 70 m, the lone lane three 28.28 m legs in one edge
    assert lengths == [70.0, 84.853, 100.0, 100.0, 100.0, 100.0]
    assert {e.id for e in net.edges} >= {"0-0", "0-1", "1-0", "1-1", "2-0", "3-0"}


def test_osm_extract_edges():
    net = read_network("sample_projects/helsinki/Helsinki.osm.pbf", crs="EPSG:3067")
    assert len(net.edges) == 1112
    assert sum(e.length_m for e in net.edges) == pytest.approx(32264.7, abs=1.0)
    assert {e.highway for e in net.edges} <= set(DRIVABLE)
    assert "footway 1097" in net.notes[0]
    from geoloc_studio.forecast.network import parse_highways

    assert parse_highways("drivable") == DRIVABLE and parse_highways("primary, residential") == ("primary", "residential")
    assert parse_highways("all") is None  # every class (it once selected a class named "all": no edges)
    every = read_network("sample_projects/helsinki/Helsinki.osm.pbf", crs="EPSG:3067", highways=parse_highways("all"))
    assert len(every.edges) > len(net.edges) and "footway" in {e.highway for e in every.edges}


def test_short_fully_denied_edge_counts():
    from geoloc_studio.forecast.network import Edge

    edge = Edge("e", "e", "", "", np.array([[0.0, 0.0], [12.0, 0.0]]))
    part = {"chainage_m": np.array([0.0, 10.0, 12.0]), "availability": np.zeros(3), "min_usable": np.zeros(3, np.int16),
            "unknown": np.zeros(3, bool), "sky_view_factor": np.ones(3)}
    r = edge_rules(edge, part, settings())
    assert r.visual == [(0.0, 12.0)] and r.mode == "visual"
    part["availability"] = np.ones(3)
    assert edge_rules(edge, part, settings()).mode == "gnss"


def test_network_forecast_outputs(tmp_path):
    dsm = city_dsm(tmp_path)
    out = tmp_path / "net.gpkg"
    s = forecast_network(network_geojson(tmp_path), [dsm], TLE, out, settings(), tile_m=200.0, workers=1)
    assert s.edges == 6 and s.workers == 1 and s.tasks >= 2
    assert s.length_m == pytest.approx(554.9, abs=0.1)
    assert 0 <= s.visual_m <= s.length_m
    assert not out.with_name("net.gpkg.parts").exists()
    layers = {name for name, _ in pyogrio.list_layers(out)}
    assert {"edges", "visual_segments"} <= layers
    meta, _, wkb, cols = pyogrio.raw.read(out, layer="edges")
    fields = dict(zip(meta["fields"], cols))
    assert len(wkb) == 6 and set(fields["mode"]) <= {"gnss", "visual", "mixed"}
    np.testing.assert_allclose(fields["gnss_m"] + fields["visual_m"], fields["length_m"], atol=0.02)
    assert ((fields["min_availability"] >= 0) & (fields["min_availability"] <= fields["mean_availability"])).all()
    con = sqlite3.connect(out)
    styles = dict(con.execute("SELECT f_table_name, styleQML FROM layer_styles WHERE useAsDefault = 1"))
    con.close()
    assert set(styles) == {"edges", "visual_segments"} and 'attr="mode"' in styles["edges"]
    doc = json.loads(out.with_suffix(".json").read_text())
    assert doc["totals"]["edges"] == 6 and len(doc["edges"]) == 6
    assert sum(e["visual_m"] for e in doc["edges"]) == pytest.approx(doc["totals"]["visual_m"], abs=0.1)
    assert doc["totals"]["storage_paper_bytes"] == pytest.approx(doc["totals"]["visual_m"] * 3e5, abs=3e5 * 0.05)
    # The same street forecast with more buildings' worth of horizon (a longer ray) can only lose sky.
    s2 = forecast_network(network_geojson(tmp_path), [dsm], TLE, tmp_path / "net2.gpkg", settings(max_distance_m=300.0),
                          tile_m=200.0, workers=1)
    assert s2.visual_m >= s.visual_m - 1e-6


def test_network_command_and_errors(tmp_path, capsys):
    dsm = city_dsm(tmp_path)
    roads = network_geojson(tmp_path)
    args = ["forecast-network", str(roads), "--dsm", str(dsm), "--tle", *map(str, TLE), "--start",
            "2022-02-04T09:00:00Z", "--end", "2022-02-04T10:00:00Z", "--step-s", "1800", "--max-distance-m", "120",
            "--azimuth-step-deg", "10", "--workers", "1", "-o"]
    assert main([*args, str(tmp_path / "n.gpkg")]) == 0
    out = capsys.readouterr()
    assert "wrote" in out.out and "6 edges, 0.55 km" in out.out and "predicted map-pack storage" in out.out
    assert "tiles (100 %)" in out.err
    assert main([*args, str(tmp_path / "n.csv")]) == 1
    assert "n.csv: the output must be a .gpkg" in capsys.readouterr().err
    empty = tmp_path / "empty.geojson"
    empty.write_text('{"type": "FeatureCollection", "features": []}')
    with pytest.raises(InputError, match="no road lines"):
        read_network(empty, crs="EPSG:27700")


def test_resume_from_parts_written_by_tasks(tmp_path, monkeypatch):
    """Parts hold the tasks' output rows: a run stopped after its first task and resumed writes the
    same GeoPackage rows and JSON as a run straight through; so does writing them in batches of 2
    edges (the client's memory is one batch's Python objects)."""
    import sqlite3

    from geoloc_studio.forecast import network
    dsm, roads = city_dsm(tmp_path), network_geojson(tmp_path)
    whole = forecast_network(roads, [dsm], TLE, tmp_path / "whole.gpkg", settings(), tile_m=200.0, workers=1)

    def stop_after_first(p):
        if p.done >= 1:
            raise KeyboardInterrupt

    out = tmp_path / "resumed.gpkg"
    with pytest.raises(KeyboardInterrupt):
        forecast_network(roads, [dsm], TLE, out, settings(), tile_m=200.0, workers=1, progress=stop_after_first)
    assert len(list(out.with_name("resumed.gpkg.parts").glob("*.npz"))) == 1
    monkeypatch.setattr(network, "WRITE_BATCH", 2)
    resumed = forecast_network(roads, [dsm], TLE, out, settings(), tile_m=200.0, workers=1)
    with sqlite3.connect(out) as con:  # one style per layer, not one per batch
        assert sorted(con.execute("SELECT f_table_name FROM layer_styles")) == [("edges",), ("visual_segments",)]
    assert resumed.tasks_resumed == 1 and resumed.tasks == whole.tasks
    for layer in ("edges", "visual_segments"):
        a = pyogrio.raw.read(tmp_path / "whole.gpkg", layer=layer)
        b = pyogrio.raw.read(out, layer=layer)
        assert a[0]["fields"].tolist() == b[0]["fields"].tolist() and list(a[2]) == list(b[2])
        for ca, cb in zip(a[3], b[3]):
            assert ca.tolist() == cb.tolist()
    da, db = (json.loads(p.with_suffix(".json").read_text()) for p in (tmp_path / "whole.gpkg", out))
    assert da["edges"] == db["edges"] and len(da["edges"]) == 6
    timing = {"tasks_resumed", "seconds", "worker_cpu_s", "peak_worker_rss_mb", "task_cpu_s", "driver_s"}
    assert {k: v for k, v in da["totals"].items() if k not in timing} == \
        {k: v for k, v in db["totals"].items() if k not in timing}
    # Each edge's JSON entry (made in its task) agrees with its GeoPackage row.
    _, _, _, cols = pyogrio.raw.read(out, layer="edges")
    assert [e["edge_id"] for e in db["edges"]] == cols[0].tolist()
    np.testing.assert_allclose([e["visual_m"] for e in db["edges"]], cols[5])
