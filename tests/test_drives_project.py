"""A project's drives as the app shows them: scan cache, track in the working CRS, coverage, drive add."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from app_fixtures import write_poor_gnss_project
from geoloc_studio.drives.coverage import SegmentCoverage
from geoloc_studio.drives.project_drives import (
    _bridge_gaps,
    add_drive,
    best_drive_for,
    inspect_project_drives,
    segment_coverage,
)
from geoloc_studio.errors import InputError
from geoloc_studio.project import Project


def test_bridge_gaps_puts_no_fix_epochs_on_the_route_by_time():
    # An L-shaped route: 0..100 m east, then 100 m north. Fixes at chainage 50 and 150, a gap between.
    route = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]])
    t = np.arange(6, dtype=np.int64) * 10**9
    ok = np.array([False, True, False, False, True, False])
    x = np.array([0.0, 50.0, 0.0, 0.0, 101.0, 0.0])
    y = np.array([0.0, 1.0, 0.0, 0.0, 50.0, 0.0])
    xs, ys = _bridge_gaps(t, ok, x, y, route)
    # Chainage 50 + 100/3 and 50 + 200/3, on the centreline round the corner (not on the chord).
    np.testing.assert_allclose(xs, [np.nan, 50, 83.333333, 100, 101, np.nan], atol=1e-5)
    np.testing.assert_allclose(ys, [np.nan, 1, 0, 16.666667, 50, np.nan], atol=1e-5)
    xs, _ = _bridge_gaps(t, ok, x, y, None)
    assert np.isnan(xs[2]) and xs[1] == 50


def test_best_drive_prefers_project_order_among_covering_then_most_frames():
    rows = [SegmentCoverage("s", 0, 10, "a", 40, 0.5, False), SegmentCoverage("s", 0, 10, "b", 90, 0.99, True),
            SegmentCoverage("s", 0, 10, "c", 80, 0.97, True)]
    assert best_drive_for("s", rows, ["a", "c", "b"]) == "c"
    assert best_drive_for("s", rows[:1], ["a"]) == "a"
    assert best_drive_for("s", [SegmentCoverage("s", 0, 10, "a", 0, 0.0, False)], ["a"]) is None


def test_inspect_caches_scans_and_reports_missing_files(tmp_path):
    root = write_poor_gnss_project(tmp_path / "p")
    project = Project.load(root)
    first = inspect_project_drives(project)[0]
    assert first.exists and not first.cached and first.frames == 50
    assert first.status_shares() == {"fix": 1.0}
    # Fixes land on the 200 m route (x from 530000 + 50 to + 148, 3 m noise).
    assert np.nanmin(first.fix_x_m) > 530040 and np.nanmax(first.fix_x_m) < 530160
    again = inspect_project_drives(project)[0]
    assert again.cached and again.info == first.info
    np.testing.assert_array_equal(again.fix_status, first.fix_status)
    rows = segment_coverage([again], project.model.segments, 10.0)
    # Coverage counts only the frames a build can place: with 3 m fixes and no RTK-grade one, none
    # (the build of this drive fails with "only 0 frames ... fall in chainage", test_app_drives_jobs).
    assert rows[0].segment_id == "seg-001" and rows[0].frames == 0 and not rows[0].covered

    (root / "drives" / "poor.mcap").unlink()
    gone = inspect_project_drives(project)[0]
    assert not gone.exists and gone.info is None and "poor.mcap is missing" in gone.error


def test_add_drive_records_it_and_rejects_bad_files(tmp_path):
    root = write_poor_gnss_project(tmp_path / "p")
    project = Project.load(root)
    copy = tmp_path / "p" / "drives" / "second.mcap"
    shutil.copy(root / "drives" / "poor.mcap", copy)
    entry, info = add_drive(project, copy)
    assert (entry.name, entry.path) == ("second", "drives/second.mcap")
    assert entry.topics["gnss"] == info.topics["gnss"] and info.image["decodable"] == 50
    project.save()
    assert [d.name for d in Project.load(root).model.inputs.drives] == ["poor", "second"]

    with pytest.raises(InputError, match=r"nope\.mcap: no such file"):
        add_drive(project, tmp_path / "nope.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all" * 10)
    with pytest.raises(InputError, match=r"junk\.mcap"):
        add_drive(project, junk)
    with pytest.raises(InputError, match="drive name 'a b'"):
        add_drive(project, copy, name="a b")
