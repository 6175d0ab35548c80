"""Hostile DSM/DTM tiles: empty, NaN, infinite, damaged bytes, rotated, geographic, partial coverage."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hostile_kit import (
    X0,
    Y0,
    assert_refused,
    canyon_heights,
    case,
    cases,
    make_world,
    needs_tle,
    run,
    with_toml,
    write_tif,
)
from rasterio.transform import Affine, from_origin

pytestmark = needs_tle
ORIGIN = from_origin(X0 - 100, Y0 + 400, 1, 1)


def flipped_bytes(path):
    """2000 float32 cells' bytes overwritten: what a bad sector or a broken copy does (values up to +-3.4e38)."""
    z = canyon_heights()
    rng = np.random.default_rng(7)
    raw = z.view(np.uint32).copy()
    idx = rng.choice(raw.size, 2000, replace=False)
    raw.ravel()[idx] = rng.choice([0x7F7FFFFF, 0xFF7FFFFF, 0x7F000000], 2000)
    write_tif(path, raw.view(np.float32), ORIGIN, nodata=None)


def writers():
    z = canyon_heights()
    return [
        ("all-nodata", lambda p: write_tif(p, np.full_like(z, -9999.0), ORIGIN), "nodata"),
        ("all-nan", lambda p: write_tif(p, np.full_like(z, np.nan), ORIGIN, nodata=None), "nodata"),
        ("inf", lambda p: write_tif(p, np.where(z > 40, np.inf, z), ORIGIN), "infinite heights"),
        ("flipped-bytes", flipped_bytes, "outside -500..9000 m"),
        ("feet-or-nodata-unset", lambda p: write_tif(p, np.where(z > 40, -32768.0, z), ORIGIN, nodata=None),
         "outside -500..9000 m"),
        ("rotated", lambda p: write_tif(p, z, ORIGIN * Affine.rotation(20)), "rotated"),
        ("geographic", lambda p: write_tif(p, z, from_origin(-0.12, 51.52, 1e-5, 1e-5), crs="EPSG:4326"),
         "not projected"),
        ("no-crs", lambda p: write_tif(p, z, ORIGIN, crs=None), "no CRS"),
        ("not-a-raster", lambda p: p.write_text("P1\n# a netpbm? no\n"), "not a readable raster"),
        ("zero-bytes", lambda p: p.write_bytes(b""), "not a readable raster"),
        ("rgb-bytes", lambda p: write_tif(p, np.full_like(z, 3), ORIGIN, nodata=None, dtype="uint8") and None,
         None),  # a uint8 raster of plausible heights is accepted: it is a (coarse) height grid
    ]


@pytest.mark.parametrize(("label", "write", "words"), cases("DSM/DTM", [w for w in writers() if w[2]]))
def test_bad_dsm_is_refused_by_check_and_forecast(tmp_path, capsys, label, write, words):
    w = make_world(tmp_path)
    write(w.project / "dsm.tif")
    w.freeze()
    assert_refused(run(capsys, "check", w.project), 1, "dsm.tif", words)
    assert_refused(run(capsys, "forecast", w.project, "--no-cache"), 1, "dsm.tif", words)
    w.assert_untouched()


@pytest.mark.parametrize(("label", "write", "words"), cases("DSM/DTM", [w for w in writers() if w[0] in
                                                                ("inf", "rotated", "geographic", "all-nan")]))
def test_bad_dtm_is_refused(tmp_path, capsys, label, write, words):
    w = make_world(tmp_path, with_toml('dsm = ["dsm.tif"]', 'dsm = ["dsm.tif"]\ndtm = "dtm.tif"'))
    write(w.project / "dtm.tif")
    w.freeze()
    assert_refused(run(capsys, "check", w.project), 1, "dtm.tif", words)
    if label != "all-nan":  # an empty DTM only loses the ground under the route: the forecast says so
        assert_refused(run(capsys, "forecast", w.project, "--no-cache"), 1, "dtm.tif", words)
    w.assert_untouched()


@case("DSM/DTM")
def test_dsm_is_a_folder(tmp_path, capsys):
    w = make_world(tmp_path)
    (w.project / "dsm.tif").unlink()
    (w.project / "dsm.tif").mkdir()
    w.freeze()
    assert_refused(run(capsys, "check", w.project), 1, "dsm.tif", "is a folder")
    assert_refused(run(capsys, "forecast", w.project), 1, "dsm.tif", "is a folder")


@case("DSM/DTM")
def test_horizon_refuses_a_geographic_dsm(tmp_path, capsys):
    w = make_world(tmp_path)
    write_tif(w.victim / "geo.tif", canyon_heights(), from_origin(-0.12, 51.52, 1e-5, 1e-5), crs="EPSG:4326")
    (tmp_path / "pts.csv").write_text("id,x,y\na,-0.119,51.519\n")
    w.freeze()
    assert_refused(run(capsys, "horizon", w.victim / "geo.tif", tmp_path / "pts.csv", "-o", tmp_path / "h.csv"), 1,
                   "geo.tif", "not projected")
    assert not (tmp_path / "h.csv").exists()


@case("DSM/DTM", 3)
def test_partial_dsm_three_states(tmp_path, capsys):
    """A DSM that stops 20 m short of the route's west end (max_distance_m is 60 m): the canyon is still
    denied, the open street beyond the DSM's reach is unknown, never denied or open sky."""
    full = make_world(tmp_path / "full")
    rc, out, err = run(capsys, "forecast", full.project, "--json")
    assert rc == 0, err
    full_segments = [(s["start_m"], s["end_m"]) for s in json.loads(out)["segments"]]
    z = canyon_heights()[:, 80:]  # columns 80.. : x from X0 - 20
    w = make_world(tmp_path / "partial")
    write_tif(w.project / "dsm.tif", z, from_origin(X0 - 20, Y0 + 400, 1, 1))
    w.freeze()
    text = assert_refused(run(capsys, "check", w.project), 0, "WARN coverage", "missing:", "request DSM tiles for the bbox")
    assert f"bbox {X0 - 60:.0f}," in text  # the extent to request starts at the route buffered by 60 m
    rc, out, err = run(capsys, "forecast", w.project, "--json", "--samples-csv", w.project / "samples.csv")
    assert rc == 0, err
    res = json.loads(out)
    assert res["unknown_samples"] > 0 and res["unknown_length_m"] > 0
    # what the DSM shows is evaluated as with the full DSM: the same denied segments, the unknown west end
    # neither denied nor open
    assert [(s["start_m"], s["end_m"]) for s in res["segments"]] == full_segments and full_segments
    assert res["denied_length_m"] < 150
    rows = (w.project / "samples.csv").read_text().splitlines()
    assert rows[0].endswith(",state") and any(r.endswith(",unknown") for r in rows[1:])
    assert any(r.endswith(",denied") for r in rows[1:]) and any(r.endswith(",gnss") for r in rows[1:])
    w.assert_untouched(project_file_too=False)
