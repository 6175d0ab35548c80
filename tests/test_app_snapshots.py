"""SVG snapshots of every screen at a fixed terminal size (no clocks or timings on screen).

Update after an intended change with ``pytest tests/test_app_snapshots.py --snapshot-update``
and look at the SVGs in ``tests/__snapshots__/``.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from app_fixtures import open_and_wait, wait_until, write_poor_gnss_project
from geoloc_studio.app.session import Change
from geoloc_studio.app.studio import GeolocApp
from test_app_drives_jobs import _with_drives

SIZE = (160, 50)


@pytest.fixture(autouse=True)
def _home_is_tmp(tmp_path, monkeypatch):
    """The title shows the project folder from ``~``: the same in every run (``~/canyon``)."""
    monkeypatch.setenv("HOME", str(tmp_path))


def _at(app, chainage_m: float) -> None:
    app.move_cursor(int(np.argmin(np.abs(app.session.samples.chainage_m - chainage_m))))


def _before(*keys: str, chainage_m: float | None = None, epoch: int | None = None, drives: bool = False):
    async def run_before(pilot) -> None:
        app = pilot.app
        await open_and_wait(pilot)
        if drives:
            await wait_until(pilot, lambda: app.session.drives is not None, what="the drives")
        if chainage_m is not None:
            _at(app, chainage_m)
        if epoch is not None:
            app.session.epoch = epoch
            app.refresh_panes(Change.SKY)
        for key in keys:
            await pilot.press(key)
        await pilot.pause()
        app.clear_notifications()
        await pilot.pause()

    return run_before


def test_snapshot_overview(snap_compare, forecast_project):
    assert snap_compare(GeolocApp(forecast_project), terminal_size=SIZE, run_before=_before("1"))


def test_snapshot_overview_at_80x24(snap_compare, forecast_project):
    # Every tab named by its key and the shown one by its name too: the bar no longer scrolls.
    assert snap_compare(GeolocApp(forecast_project), terminal_size=(80, 24), run_before=_before("1"))


def test_snapshot_route(snap_compare, forecast_project):
    assert snap_compare(GeolocApp(forecast_project), terminal_size=SIZE, run_before=_before("2", chainage_m=1000.0, epoch=4))


def test_snapshot_sky(snap_compare, forecast_project):
    assert snap_compare(
        GeolocApp(forecast_project), terminal_size=SIZE, run_before=_before("3", "full_stop", chainage_m=1000.0, epoch=3)
    )


def test_snapshot_segments_after_a_split(snap_compare, forecast_project):
    assert snap_compare(GeolocApp(forecast_project), terminal_size=SIZE, run_before=_before("4", "x", chainage_m=1200.0))


def test_snapshot_help(snap_compare, forecast_project):
    assert snap_compare(GeolocApp(forecast_project), terminal_size=SIZE, run_before=_before("2", "question_mark"))


def test_snapshot_quit_asks(snap_compare, forecast_project):
    assert snap_compare(GeolocApp(forecast_project), terminal_size=SIZE, run_before=_before("2", "q"))


def test_snapshot_drives(snap_compare, forecast_project, monkeypatch):
    _with_drives(forecast_project)  # the committed Foxglove clip and a missing sample drive
    monkeypatch.chdir(forecast_project.parent)  # the generate-sample hint names the project relative to here
    assert snap_compare(GeolocApp(forecast_project), terminal_size=SIZE, run_before=_before("5", drives=True))


def test_snapshot_route_with_a_drive_track(snap_compare, forecast_project):
    _with_drives(forecast_project)
    assert snap_compare(GeolocApp(forecast_project), terminal_size=SIZE,
                        run_before=_before("2", "plus", "plus", chainage_m=960.0, drives=True))


_STAMP = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00")


def test_snapshot_jobs_after_a_failed_build(snap_compare, tmp_path):
    async def run_before(pilot) -> None:
        app = pilot.app
        await open_and_wait(pilot, checks=False)
        await wait_until(pilot, lambda: app.session.drives is not None, what="the drives")
        await pilot.press("4", "b", "enter")
        await wait_until(pilot, lambda: any(j.status == "failed" for j in app.session.jobs.values()), 60, "the job")
        # The wall clock is the only thing that differs between runs: the log's time stamps and
        # the elapsed time. Mask them, keep everything the job reported.
        view = app.session.jobs[1]
        app.session.jobs[1] = dataclasses.replace(view, log_tail=tuple(_STAMP.sub("YYYY-MM-DDTHH:MM:SS", x) for x in view.log_tail))
        app.session.job_times.started[1] = app.session.job_times.ended[1]
        app.refresh_panes(Change.JOBS)
        app.clear_notifications()
        await pilot.pause()

    root = write_poor_gnss_project(tmp_path / "poor")
    assert snap_compare(GeolocApp(root), terminal_size=SIZE, run_before=run_before)


def test_snapshot_time_of_day(snap_compare, forecast_project):
    # The first segment selected, the time marker at 08:00 (epoch 4 of the 30 min window).
    assert snap_compare(GeolocApp(forecast_project), terminal_size=SIZE, run_before=_before("9", "n", epoch=4))


def test_snapshot_time_of_day_at_80x24(snap_compare, forecast_project):
    assert snap_compare(GeolocApp(forecast_project), terminal_size=(80, 24), run_before=_before("9", "n", epoch=4))


def test_snapshot_log_searched(snap_compare, forecast_project):
    from datetime import datetime

    async def run_before(pilot) -> None:
        app = pilot.app
        await open_and_wait(pilot)
        await wait_until(pilot, lambda: app.session.drives is not None, what="the drives")  # they log too
        app.report("warning", "the DSM tile dsm.tif ends 200 m short of the route: add a tile", notify=False)
        await pilot.press("7")
        panel = app.log_pane.log_panel
        # The clock and the temporary folder are the only things that differ between runs.
        panel.entries = [(level, text.replace(str(forecast_project), "PROJECT")) for level, text in panel.entries]
        panel.times = [datetime(2026, 1, 5, 9, 30, k) for k in range(len(panel.times))]
        panel.rewrite()
        await pilot.press("slash", *"dsm", "enter")  # Enter: back to the log (no blinking cursor to snap)
        await pilot.pause()
        app.clear_notifications()
        await pilot.pause()

    assert snap_compare(GeolocApp(forecast_project), terminal_size=SIZE, run_before=run_before)
