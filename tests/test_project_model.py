"""The project file: load, precise validation errors, migration chain, atomic comment-keeping save."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import pytest

from geoloc_studio.project import Project, ProjectError, Segment
from geoloc_studio.project import project as project_module

GOOD = textwrap.dedent(
    """\
    # Survey of the test street: keep this comment
    schema_version = 1
    name = "test"
    crs = "EPSG:27700"  # British National Grid

    [inputs]
    dsm = ["dsm.tif"]
    elements = ["gps.txt"]

    [inputs.route]
    path = "route.geojson"

    [forecast]
    # 2 degree rays, as in the paper
    azimuth_step_deg = 2.0
    start_utc = 2022-02-04T06:00:00Z
    end_utc = 2022-02-05T06:00:00Z

    [[segments]]
    id = "seg-001"
    start_m = 100.0
    end_m = 200.0
    mode = "visual"
    source = "manual"
    note = "checked on site"
    """
)


def write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "project.toml").write_text(text)
    return tmp_path


def load_error(tmp_path: Path, text: str) -> str:
    with pytest.raises(ProjectError) as exc:
        Project.load(write(tmp_path, text))
    return str(exc.value)


def test_load_good_project(tmp_path):
    p = Project.load(write(tmp_path, GOOD))
    assert p.model.forecast.azimuth_step_deg == 2.0
    assert p.model.forecast.sample_spacing_m == 5.0  # default
    assert p.model.segments[0].note == "checked on site"
    assert p.resolve("dsm.tif") == (tmp_path / "dsm.tif").resolve()
    assert p.relative(tmp_path / "sub" / "x.tif") == "sub/x.tif"
    # outside the folder: absolute, so that moving the project keeps the path valid (issue 12)
    assert p.relative(tmp_path.parent / "y.tif") == (tmp_path.parent / "y.tif").resolve().as_posix()


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("azimuth_step_deg = 2.0", "azimuth_step_deg = -2",
         "project.toml: forecast.azimuth_step_deg = -2: must be > 0 and divide 360"),
        ("azimuth_step_deg = 2.0", "azimuth_step_deg = 7",
         "project.toml: forecast.azimuth_step_deg = 7: must be > 0 and divide 360"),
        ("azimuth_step_deg = 2.0", "azimuth_stp_deg = 2.0",
         "project.toml: forecast.azimuth_stp_deg: unknown key (did you mean 'azimuth_step_deg'?)"),
        ('crs = "EPSG:27700"', 'crs = "EPSG:4326"',
         "project.toml: crs = 'EPSG:4326': must be a projected CRS in metres"),
        ('crs = "EPSG:27700"', 'crs = "EPSG:99999999"',
         "project.toml: crs = 'EPSG:99999999': is not a CRS that PROJ knows"),
        ("end_m = 200.0", "end_m = 50.0",
         "project.toml: segments[0]: end_m (50) must be greater than start_m (100)"),
        ('mode = "visual"', 'mode = "lidar"',
         "project.toml: segments[0].mode = 'lidar': Input should be 'gnss' or 'visual'"),
        ("end_utc = 2022-02-05T06:00:00Z", "end_utc = 2022-02-03T06:00:00Z",
         "project.toml: forecast: end_utc (2022-02-03T06:00:00Z) must be after start_utc"),
        ("start_utc = 2022-02-04T06:00:00Z", "start_utc = 2022-02-04T06:00:00",
         "project.toml: forecast.start_utc = 2022-02-04T06:00:00: must include a UTC offset"),
        ('[inputs.route]\npath = "route.geojson"', "[inputs.route]",
         "project.toml: inputs.route.path: is required but missing"),
        ('name = "test"', 'name = "test"\ncolour = "red"',
         "project.toml: colour: unknown key (known keys:"),
    ],
)
def test_each_rule_has_a_precise_message(tmp_path, old, new, expected):
    assert old in GOOD
    assert expected in load_error(tmp_path, GOOD.replace(old, new))


@pytest.mark.parametrize(
    ("key", "value", "rule"),
    [
        ("sample_spacing_m", "0", "must be > 0 and <= 100"),
        ("antenna_height_m", "-1", "must be between 0 and 20"),
        ("max_distance_m", "0", "must be > 0 and <= 20000"),
        ("elevation_cutoff_deg", "90", "must be >= 0 and < 90"),
        ("step_s", "0", "must be > 0"),
        ("constellations", '["gps", "iridium"]', "unknown constellation(s) ['iridium']"),
        ("min_satellites", "3", "must be >= 4"),
        ("max_pdop", "0.5", "must be >= 1"),
        ("availability_threshold", "1.5", "must be > 0 and <= 1"),
        ("min_segment_length_m", "-5", "must be >= 0"),
        ("merge_gap_m", "-1", "must be >= 0"),
        ("margin_m", "-1", "must be >= 0"),
    ],
)
def test_forecast_setting_rules(tmp_path, key, value, rule):
    text = GOOD.replace("azimuth_step_deg = 2.0", f"azimuth_step_deg = 2.0\n{key} = {value}")
    assert f"project.toml: forecast.{key} = " in load_error(tmp_path, text)
    assert rule in load_error(tmp_path, text)


def test_mapping_geoid_height_rule(tmp_path):
    text = GOOD.replace("[[segments]]", "[mapping]\ngeoid_height_m = 300\n\n[[segments]]")
    assert "project.toml: mapping.geoid_height_m = 300: must be between -110 and 90" in load_error(tmp_path, text)


def test_overlapping_and_duplicate_segments(tmp_path):
    extra = '\n[[segments]]\nid = "seg-002"\nstart_m = 150.0\nend_m = 300.0\n'
    assert "segments seg-001 (100-200 m) and seg-002 (150-300 m) overlap" in load_error(tmp_path, GOOD + extra)
    dup = '\n[[segments]]\nid = "seg-001"\nstart_m = 400.0\nend_m = 500.0\n'
    assert "segment ids must be unique; repeated: ['seg-001']" in load_error(tmp_path, GOOD + dup)


def test_all_problems_are_reported_together(tmp_path):
    text = GOOD.replace("azimuth_step_deg = 2.0", "azimuth_step_deg = -2\nmax_pdop = 0\nmargn_m = 3")
    message = load_error(tmp_path, text)
    assert len(message.splitlines()) == 3


def test_not_toml_and_missing(tmp_path):
    assert "project.toml: not valid TOML" in load_error(tmp_path, "name = \n")
    with pytest.raises(ProjectError, match=r"no project file at .*geoloc-studio new"):
        Project.load(tmp_path / "nowhere")


def test_schema_versions(tmp_path, monkeypatch):
    assert "schema_version is missing" in load_error(tmp_path, GOOD.replace("schema_version = 1\n", ""))
    assert "from a newer geoloc-studio" in load_error(tmp_path, GOOD.replace("schema_version = 1", "schema_version = 9"))
    # The chain runs each step in order: a fake v0 -> v1 step renames a key.
    def v0_to_v1(doc):
        doc["forecast"]["azimuth_step_deg"] = doc["forecast"].pop("azimuth_deg")

    monkeypatch.setattr(project_module, "MIGRATIONS", {0: v0_to_v1})
    monkeypatch.setattr(project_module, "migrate", _migrate_from_zero(project_module.migrate))
    old = GOOD.replace("schema_version = 1", "schema_version = 0").replace("azimuth_step_deg", "azimuth_deg")
    assert Project.load(write(tmp_path, old)).model.forecast.azimuth_step_deg == 2.0


def _migrate_from_zero(migrate):
    # Version 0 never existed; the real function rejects < 1, so start the chain at 0 here.
    def run(doc, path):
        version = doc["schema_version"]
        while version < 1:
            project_module.MIGRATIONS[version](doc)
            version += 1
        doc["schema_version"] = version
        return migrate(doc, path)

    return run


def test_save_keeps_comments_and_order_and_writes_backup(tmp_path):
    p = Project.load(write(tmp_path, GOOD))
    p.model.forecast.margin_m = 35.0
    p.model.segments = [*p.model.segments, Segment(id="seg-002", start_m=400, end_m=450)]
    p.save()
    text = (tmp_path / "project.toml").read_text()
    assert text.startswith("# Survey of the test street: keep this comment\n")
    assert 'crs = "EPSG:27700"  # British National Grid' in text
    assert "# 2 degree rays, as in the paper" in text
    assert "margin_m = 35.0" in text
    assert text.index("[inputs]") < text.index("[forecast]") < text.index("[[segments]]")
    assert (tmp_path / "project.toml.bak").read_text() == GOOD
    again = Project.load(tmp_path)
    assert [s.id for s in again.model.segments] == ["seg-001", "seg-002"]
    assert again.model.forecast.margin_m == 35.0


def test_save_unchanged_is_byte_identical(tmp_path):
    p = Project.load(write(tmp_path, GOOD))
    p.save()
    assert (tmp_path / "project.toml").read_text() == GOOD


def test_invalid_edit_is_never_written(tmp_path):
    p = Project.load(write(tmp_path, GOOD))
    p.model.segments.append(Segment(id="seg-009", start_m=150, end_m=160))  # overlaps, bypassing assignment
    with pytest.raises(ProjectError, match="overlap"):
        p.save()
    assert (tmp_path / "project.toml").read_text() == GOOD


def test_atomic_save_survives_a_crash_mid_write(tmp_path, monkeypatch):
    p = Project.load(write(tmp_path, GOOD))
    p.model.forecast.margin_m = 99.0

    real_fsync = os.fsync

    def crash(fd):
        # The temp file is written but not yet renamed: simulate power loss right here.
        raise OSError("simulated crash during fsync")

    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(OSError, match="simulated crash"):
        p.save()
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert (tmp_path / "project.toml").read_text() == GOOD
    assert Project.load(tmp_path).model.forecast.margin_m == 20.0
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]


def test_saved_files_keep_their_mode_and_new_ones_follow_the_umask(tmp_path):
    from geoloc_studio.fsutil import atomic_write_text

    f = write(tmp_path, GOOD) / "project.toml"
    f.chmod(0o640)
    p = Project.load(tmp_path)
    p.model.forecast.margin_m = 1.0
    p.save()
    assert f.stat().st_mode & 0o777 == 0o640
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "new.txt", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "new.txt").stat().st_mode & 0o777 == 0o644


def test_mapping_lever_arm_rule(tmp_path):
    text = GOOD.replace("[[segments]]", "[mapping]\nantenna_above_camera_m = -12\n\n[[segments]]")
    assert "project.toml: mapping.antenna_above_camera_m = -12: must be between -5 and 5" in load_error(tmp_path, text)


@pytest.mark.parametrize(("crs", "expected"), [
    ("EPSG:4326", "project.toml: crs = 'EPSG:4326': must be a projected CRS in metres"),
    ("EPSG:99999999", "project.toml: crs = 'EPSG:99999999': is not a CRS that PROJ knows"),
])
def test_load_can_leave_the_crs_check_for_later_and_then_fails_the_same(tmp_path, crs, expected):
    # The app draws the project before PROJ has checked its CRS (pyproj costs its first full
    # screen 0.05 s); every other rule is checked in the load, the CRS in check_crs, same words.
    (tmp_path / "project.toml").write_text(GOOD.replace('crs = "EPSG:27700"', f'crs = "{crs}"'))
    p = Project.load(tmp_path, crs_later=True)
    assert p.crs_checked is False and p.model.crs == crs
    with pytest.raises(ProjectError) as err:
        p.check_crs()
    assert expected in str(err.value) and p.crs_checked is False
    # Any other rule still fails the load itself.
    (tmp_path / "project.toml").write_text(GOOD.replace("azimuth_step_deg = 2.0", "azimuth_step_deg = 7"))
    with pytest.raises(ProjectError, match="azimuth_step_deg"):
        Project.load(tmp_path, crs_later=True)
    (tmp_path / "project.toml").write_text(GOOD)
    good = Project.load(tmp_path, crs_later=True)
    good.check_crs()
    assert good.crs_checked and Project.load(tmp_path).crs_checked


def test_a_file_that_fails_anyway_names_its_crs_problem_too_when_the_check_was_left_for_later(tmp_path):
    bad = GOOD.replace('crs = "EPSG:27700"', 'crs = "EPSG:4326"')
    for other in (bad.replace("azimuth_step_deg = 2.0", "azimuth_step_deg = 7"), bad.replace('name = "test"', 'name = "test"\ncolour = 1')):
        (tmp_path / "project.toml").write_text(other)
        with pytest.raises(ProjectError) as err:
            Project.load(tmp_path, crs_later=True)
        assert "crs = 'EPSG:4326': must be a projected CRS" in str(err.value)
