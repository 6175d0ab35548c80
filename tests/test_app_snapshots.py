"""SVG snapshots of every screen at a fixed terminal size (no clocks or timings on screen).

Update after an intended change with ``pytest tests/test_app_snapshots.py --snapshot-update``
and look at the SVGs in ``tests/__snapshots__/``.
"""

from __future__ import annotations

import numpy as np

from geoloc_studio.app.studio import GeolocApp
from app_fixtures import forecast_project, open_and_wait  # noqa: F401

SIZE = (160, 50)


def _at(app, chainage_m: float) -> None:
    app.cursor = int(np.argmin(np.abs(app.samples.chainage_m - chainage_m)))
    app._cursor_changed()


def _before(*keys: str, chainage_m: float | None = None, epoch: int | None = None):
    async def run_before(pilot) -> None:
        app = pilot.app
        await open_and_wait(pilot)
        if chainage_m is not None:
            _at(app, chainage_m)
        if epoch is not None:
            app.epoch = epoch
            app._refresh_sky()
        for key in keys:
            await pilot.press(key)
        await pilot.pause()
        app.clear_notifications()
        await pilot.pause()

    return run_before


def test_snapshot_overview(snap_compare, forecast_project):
    assert snap_compare(GeolocApp(forecast_project), terminal_size=SIZE, run_before=_before("1"))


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
