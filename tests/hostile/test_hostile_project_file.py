"""Hostile project files: names that are paths, control characters, impossible numbers, broken TOML."""

from __future__ import annotations

import os

import pytest
from hostile_kit import PROJECT_TOML, assert_refused, case, cases, make_world, needs_tle, run, with_toml

SEGMENT = '\n[[segments]]\nid = "{id}"\nstart_m = 80.0\nend_m = 140.0\n'
DRIVE = '\n[[inputs.drives]]\nname = "{name}"\npath = "d.mcap"\n'
BUILD = '\n[[map_builds]]\nsegment_id = "{id}"\ndrive = "{drive}"\n'

BAD_NAMES = ["../../../victim", "/tmp/abs", ".hidden", "a/b", "..", "seg--x", "seg 1", "ség", "x" * 65, ""]


def _with_drives_table(toml: str, body: str) -> str:
    # [[inputs.drives]] must follow [inputs] before other tables: put it right after inputs.route
    return toml.replace('path = "route.csv"\n', 'path = "route.csv"\n' + body, 1)


@needs_tle
@pytest.mark.parametrize("bad", cases("project file", BAD_NAMES))
def test_segment_id_that_is_not_a_name(tmp_path, capsys, bad):
    w = make_world(tmp_path, PROJECT_TOML + SEGMENT.format(id=bad))
    text = assert_refused(run(capsys, "check", w.project), 1, "project.toml", "segments[0].id")
    assert "letters, digits" in text or "at least 1 character" in text
    w.assert_untouched()


@needs_tle
@pytest.mark.parametrize("bad", cases("project file", ["../victim", "/etc", "a.b/c", "x--y"]))
def test_drive_name_that_is_not_a_name(tmp_path, capsys, bad):
    w = make_world(tmp_path, _with_drives_table(PROJECT_TOML, DRIVE.format(name=bad)))
    assert_refused(run(capsys, "check", w.project), 1, "project.toml", "inputs.drives[0].name", "letters, digits")
    w.assert_untouched()


@needs_tle
@pytest.mark.parametrize(("field", "seg", "drive"), cases("project file", [("segment_id", "../../victim", "mapping"),
                                                                    ("drive", "seg-001", "../../victim")]))
def test_map_build_job_names(tmp_path, capsys, field, seg, drive):
    w = make_world(tmp_path, PROJECT_TOML + BUILD.format(id=seg, drive=drive))
    assert_refused(run(capsys, "check", w.project), 1, "project.toml", f"map_builds[0].{field}", "letters, digits")
    w.assert_untouched()


@needs_tle
@pytest.mark.parametrize(("key", "value", "words"), cases("project file", [
    ("name", '"\\u001b]0;pwned\\u0007\\u001b[2J"', "control characters"),
    ("description", '"line\\rover"', "control characters"),
]))
def test_control_characters_in_project_strings(tmp_path, capsys, key, value, words):
    toml = PROJECT_TOML.replace('name = "tiny"', 'name = "tiny"\ndescription = ""') if key == "description" else PROJECT_TOML
    old = f'{key} = "tiny"' if key == "name" else 'description = ""'
    w = make_world(tmp_path, toml.replace(old, f"{key} = {value}"))
    text = assert_refused(run(capsys, "check", w.project), 1, "project.toml", key, words)
    assert "\x1b" not in text and "\x07" not in text
    w.assert_untouched()


@needs_tle
@pytest.mark.parametrize(("old", "new", "needle"), cases("project file", [
    ("step_s = 600", "step_s = 9223372036854775807", "forecast.step_s"),
    ("step_s = 600", "step_s = 0", "forecast.step_s"),
    ("step_s = 600", "step_s = 1\nend_utc_x = 1", "end_utc_x"),
    ("sample_spacing_m = 10.0", "sample_spacing_m = nan", "forecast.sample_spacing_m"),
    ("sample_spacing_m = 10.0", "sample_spacing_m = -1", "forecast.sample_spacing_m"),
    ("azimuth_step_deg = 10.0", "azimuth_step_deg = 7", "forecast.azimuth_step_deg"),
    ("max_distance_m = 60.0", "max_distance_m = inf", "forecast.max_distance_m"),
    ("margin_m = 10.0", "margin_m = -5", "forecast.margin_m"),
    ('end_utc = 2022-02-04T06:20:00Z', 'end_utc = 2022-02-04T05:00:00Z', "end_utc"),
    ('start_utc = 2022-02-04T06:00:00Z', 'start_utc = 2022-02-04T06:00:00', "forecast.start_utc"),
    ('crs = "EPSG:27700"', 'crs = "EPSG:4326"', "crs"),
    ('constellations = ["gps"]', 'constellations = ["gps", "gps"]', "forecast.constellations"),
    ("schema_version = 1", 'schema_version = "1"', "schema_version"),
    ("schema_version = 1", "schema_version = 99", "newer geoloc-studio"),
]))
def test_impossible_settings(tmp_path, capsys, old, new, needle):
    w = make_world(tmp_path, with_toml(old, new))
    assert_refused(run(capsys, "check", w.project), 1, "project.toml", needle)
    w.assert_untouched()


@needs_tle
@pytest.mark.parametrize(("start", "end", "needle"), cases("project file", [
    ("80.0", "inf", "segments[0].end_m"),
    ("80.0", "nan", "segments[0].end_m"),
    ("140.0", "80.0", "must be greater than start_m"),
    ("-1.0", "80.0", "segments[0].start_m"),
]))
def test_segment_bounds(tmp_path, capsys, start, end, needle):
    seg = f'\n[[segments]]\nid = "seg-001"\nstart_m = {start}\nend_m = {end}\n'
    w = make_world(tmp_path, PROJECT_TOML + seg)
    assert_refused(run(capsys, "check", w.project), 1, "project.toml", needle)
    w.assert_untouched()


@needs_tle
@case("project file")
def test_segment_beyond_the_route_end(tmp_path, capsys):
    seg = '\n[[segments]]\nid = "seg-001"\nstart_m = 150.0\nend_m = 4830.0\n'
    w = make_world(tmp_path, PROJECT_TOML + seg)
    assert_refused(run(capsys, "check", w.project), 1, "segments[0] seg-001", "end_m = 4830", "beyond the route's end",
                   "200.0 m")
    assert_refused(run(capsys, "forecast", w.project), 1, "project.toml", "segments[0] seg-001", "beyond the route's end")
    w.assert_untouched()


@needs_tle
@pytest.mark.parametrize("content", cases("project file", [b"", b"\x00\xff\xfe garbage", b"[inputs\nname=",
                                                           b"name = 'x'\nname = 'y'\n", "ü".encode("latin-1")]))
def test_unreadable_project_file(tmp_path, capsys, content):
    w = make_world(tmp_path)
    (w.project / "project.toml").write_bytes(content)
    w.freeze()
    assert_refused(run(capsys, "check", w.project), 1, "project.toml")
    w.assert_untouched()


@case("project file")
def test_project_file_is_a_folder(tmp_path, capsys):
    w = make_world(tmp_path)
    (w.project / "project.toml").unlink()
    (w.project / "project.toml").mkdir()
    w.freeze()
    assert_refused(run(capsys, "check", w.project), 1, "project.toml", "is a folder")
    w.assert_untouched(project_file_too=False)


@case("project file")
def test_project_file_symlink_loop(tmp_path, capsys):
    w = make_world(tmp_path)
    f = w.project / "project.toml"
    f.unlink()
    os.symlink(w.project / "loop.toml", f)
    os.symlink(f, w.project / "loop.toml")
    w.freeze()
    assert_refused(run(capsys, "check", w.project), 1, "project.toml")
    w.assert_untouched(project_file_too=False)


@needs_tle
@case("project file")
def test_input_path_is_a_symlink_loop(tmp_path, capsys):
    w = make_world(tmp_path, with_toml('dsm = ["dsm.tif"]', 'dsm = ["loop.tif"]'))
    os.symlink(w.project / "loop2.tif", w.project / "loop.tif")
    os.symlink(w.project / "loop.tif", w.project / "loop2.tif")
    w.freeze()
    assert_refused(run(capsys, "check", w.project), 1, "loop.tif")
    assert_refused(run(capsys, "forecast", w.project), 1, "loop.tif")
    w.assert_untouched()


@needs_tle
@pytest.mark.parametrize(("old", "new"), cases("project file", [
    ("sample_spacing_m = 10.0\nazimuth_step_deg = 10.0", "sample_spacing_m = 0.001\nazimuth_step_deg = 0.1"),
    ("step_s = 600", "step_s = 1\n"),
]))
def test_settings_that_would_exhaust_memory_are_refused_with_numbers(tmp_path, capsys, old, new):
    toml = with_toml(old, new)
    if "step_s = 1\n" in new:  # 100000 one-second epochs x 30 satellites x 21 samples is fine; make it 20000 samples
        toml = toml.replace("end_utc = 2022-02-04T06:20:00Z", "end_utc = 2022-02-05T09:00:00Z").replace(
            "sample_spacing_m = 10.0", "sample_spacing_m = 0.01")
    w = make_world(tmp_path, toml)
    text = assert_refused(run(capsys, "forecast", w.project), 1, "project.toml", "needed", "free")
    assert "GB needed" in text or "MB needed" in text
    w.assert_untouched()
    assert not (w.project / "cache" / "forecast.npz").exists()


@needs_tle
@pytest.mark.parametrize(("extra", "words"), cases("project file", [
    (["--end", "2022-02-04T05:00:00Z", "--start", "2022-02-04T06:00:00Z"], "must be after"),
    (["--dsm-is-text"], "not a readable raster"),
]))
def test_new_with_bad_inputs(tmp_path, capsys, extra, words):
    w = make_world(tmp_path)
    dsm = w.project / "dsm.tif"
    if extra == ["--dsm-is-text"]:
        dsm = w.victim / "important.txt"
        extra = []
    w.freeze()
    assert_refused(run(capsys, "new", tmp_path / "fresh", "--route", w.project / "route.csv", "--dsm", dsm,
                       "--tle", w.project / "tle" / "gps.txt", *extra), 1, words)
    assert not (tmp_path / "fresh" / "project.toml").exists()
    w.assert_untouched()
