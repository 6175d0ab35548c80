"""Hostile element sets: empty, foreign, damaged-but-checksummed, years away, malformed OMM."""

from __future__ import annotations

import pytest
from hostile_kit import GPS_TLE, assert_refused, case, cases, make_world, needs_tle, run, with_toml

pytestmark = needs_tle


def tle_checksum(line: str) -> str:
    return str(sum(int(c) if c.isdigit() else (c == "-") for c in line[:68]) % 10)


def first_set() -> tuple[str, str, str]:
    lines = GPS_TLE.read_text().splitlines()
    return lines[0], lines[1], lines[2]


def with_line2(col: slice, value: str) -> str:
    """The first GPS set with columns ``col`` of line 2 replaced, checksum recomputed."""
    name, l1, l2 = first_set()
    l2 = l2[: col.start] + value + l2[col.stop:]
    l2 = l2[:68] + tle_checksum(l2)
    return f"{name}\n{l1}\n{l2}\n"


def with_line1_epoch(epoch: str) -> str:
    name, l1, l2 = first_set()
    l1 = l1[:18] + epoch + l1[32:]
    l1 = l1[:68] + tle_checksum(l1)
    return f"{name}\n{l1}\n{l2}\n"


def project_with_elements(tmp_path, text: str | bytes):
    w = make_world(tmp_path, with_toml('elements = ["tle/gps.txt"]', 'elements = ["tle/bad.txt"]'))
    target = w.project / "tle" / "bad.txt"
    target.write_bytes(text if isinstance(text, bytes) else text.encode())
    w.freeze()
    return w


@pytest.mark.parametrize(("label", "text", "words"), cases("element sets", [
    ("eccentricity", with_line2(slice(26, 33), "9999999"), "eccentricity 0.9999999"),
    ("leo-as-gps", with_line2(slice(52, 63), "15.50000000"), "gps satellites fly at"),
    ("hyperbolic-motion", with_line2(slice(52, 63), "00.00010000"), "mean altitude"),
    ("years-away", with_line1_epoch("15035.25000000"), "days from the time window"),
    ("empty", "", "empty"),
    ("blank", "\n\n   \n", "empty"),
    ("binary", b"\x00\x01\x02\xff" * 50, "not an element-set file"),
    ("latin1", "caf\xe9\n".encode("latin-1"), "not UTF-8"),
    ("name-only", "GPS BIIR-2  (PRN 13)\n", "not an element-set file"),
    ("line1-only", first_set()[1] + "\n", "not followed by a line 2"),
    ("truncated-line2", "\n".join(first_set()[:2]) + "\n" + first_set()[2][:40] + "\n", "columns, expected 69"),
    ("omm-json-types", '[{"OBJECT_NAME": 5, "EPOCH": [], "MEAN_MOTION": "x"}]', "bad OMM record"),
    ("omm-json-deep", "[" * 100000, "invalid OMM JSON"),
    ("omm-json-scalar-list", "[1, 2, 3]", "OMM JSON must be an object"),
    ("omm-xml", "<ndm><omm><body>", "invalid OMM XML"),
    ("omm-csv", "OBJECT_NAME,EPOCH\nGPS X,notatime\n", "bad OMM record"),
]))
def test_bad_element_set_is_an_error_in_check_and_forecast(tmp_path, capsys, label, text, words):
    w = project_with_elements(tmp_path, text)
    assert_refused(run(capsys, "check", w.project), 1, "bad.txt", words)
    assert_refused(run(capsys, "forecast", w.project, "--no-cache"), 1, "bad.txt", words)
    w.assert_untouched()


@case("element sets")
def test_foreign_file_is_not_echoed(tmp_path, capsys):
    secret = "root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n"
    w = make_world(tmp_path, with_toml('elements = ["tle/gps.txt"]', f'elements = ["{tmp_path}/victim/passwd"]'))
    (w.victim / "passwd").write_text(secret)
    w.freeze()
    text = assert_refused(run(capsys, "check", w.project), 1, "passwd", "not an element-set file")
    assert "root:x" not in text and "daemon" not in text
    w.assert_untouched()


@case("element sets")
def test_new_with_an_empty_element_file(tmp_path, capsys):
    w = make_world(tmp_path)
    (w.victim / "empty.txt").write_text("")
    w.freeze()
    assert_refused(run(capsys, "new", tmp_path / "fresh", "--route", w.project / "route.csv", "--dsm",
                       w.project / "dsm.tif", "--tle", w.victim / "empty.txt"), 1, "empty.txt", "empty")
    assert not (tmp_path / "fresh" / "project.toml").exists()
    w.assert_untouched()


@case("element sets")
def test_new_writes_only_the_constellations_it_has(tmp_path, capsys):
    w = make_world(tmp_path)
    rc, _out, err = run(capsys, "new", tmp_path / "fresh", "--route", w.project / "route.csv", "--dsm",
                       w.project / "dsm.tif", "--tle", w.project / "tle" / "gps.txt")
    assert rc == 0, err
    assert 'constellations = ["gps"]' in (tmp_path / "fresh" / "project.toml").read_text()
    assert_refused(run(capsys, "check", tmp_path / "fresh"), 0, "0 problem(s)")


@case("element sets", 2)
def test_satellites_century_at_one_second_refuses_before_allocating(tmp_path, capsys):
    out = tmp_path / "sky.csv"
    text = assert_refused(run(capsys, "satellites", GPS_TLE, "--lat", "51.5", "--lon", "-0.1", "--start",
                              "2000-01-01T00:00:00Z", "--end", "2100-01-01T00:00:00Z", "--step-s", "1", "-o", out),
                          2, "3,155,760,001 epochs", "--step-s")
    assert "Traceback" not in text and not out.exists()
    # a window years from the element sets' epochs is refused as well
    assert_refused(run(capsys, "satellites", GPS_TLE, "--lat", "51.5", "--lon", "-0.1", "--start",
                       "2030-01-01T00:00:00Z", "--end", "2030-01-01T01:00:00Z", "-o", out),
                   1, "gps-ops_2022-02-04.txt", "days from the time window")
    assert not out.exists()
