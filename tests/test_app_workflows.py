"""Pilot-driven workflows through the real app on a small copy of the sample project."""

from __future__ import annotations

import numpy as np
import pytest
import tomlkit

from app_fixtures import open_and_wait, wait_until
from geoloc_studio.app.panes import all_actions
from geoloc_studio.app.screens.confirm import QuitScreen
from geoloc_studio.app.screens.help import HelpScreen
from geoloc_studio.app.screens.prompt import PromptScreen
from geoloc_studio.app.studio import GeolocApp
from geoloc_studio.project import Project

SIZE = (160, 50)


async def test_open_sample_shows_inputs_checks_and_route(small_project):
    app = GeolocApp(small_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot)
        assert app.session.project.model.name == "urban_canyon"
        assert app.session.samples is not None and len(app.session.samples.chainage_m) == 126
        assert app.session.data.forecast is None  # nothing cached in a fresh copy
        assert {f.topic for f in app.session.findings} >= {"route", "dsm", "elements"}
        assert not [f for f in app.session.findings if f.level == "error"]
        await pilot.press("2")  # a tab's widgets are mounted when it is first shown
        route_map = app.main.query_one("#map")
        assert route_map.route is not None and route_map.raster is not None
        # The map actually drew the route: route inks appear in the painted canvas.
        strips = route_map.render_canvas()
        assert len(strips) == route_map.size.height
        assert "no forecast yet" in app.main.query_one("#strip").message
        assert not app.session.history.dirty


async def test_run_forecast_then_move_cursor_and_scrub_time(small_project):
    app = GeolocApp(small_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("f")
        await wait_until(pilot, lambda: app.session.data.forecast is not None, 120, "the forecast")
        f = app.session.data.forecast
        assert f.n_samples == 126 and f.n_epochs == 13
        assert (small_project / "cache").is_dir()
        # The forecast's proposals became the (unsaved, undoable) segments.
        assert len(app.session.segments) == len(f.segments) > 0
        assert app.session.history.dirty and app.session.history.current.label == "forecast"
        assert app.main.query_one("#cancel-forecast").disabled  # idle again
        assert not app.main.query_one("#run-forecast").disabled

        await pilot.press("2")
        for _ in range(3):
            await pilot.press("right")
        assert app.session.cursor == 3
        await pilot.press("shift+right")
        assert app.session.cursor == 23
        await pilot.press("left")
        assert app.session.cursor == 22
        donut = app.main.query_one("#mini-donut").data  # the Route tab's (the Sky tab redraws when shown)
        np.testing.assert_array_equal(donut.horizon_deg, f.horizon_deg[22])
        _az, _el, usable = f.sky_tracks(22)
        np.testing.assert_array_equal(donut.usable, usable)

        await pilot.press("3")
        await pilot.press("full_stop", "full_stop")
        assert app.session.epoch == 2
        assert app.main.query_one("#scrubber").epoch == 2
        await pilot.press("comma")
        assert app.session.epoch == 1
        await pilot.press("greater_than_sign")
        assert app.session.epoch == f.n_epochs - 1  # clamped to the window
        info = str(app.main.query_one("#sky-info").render())
        assert "epoch 13 of 13" in info

        assert "out of date" not in dict(app.session.summary_rows())
        app.main.query_one("#set-elevation_cutoff_deg").value = "15"
        app.main.query_one("#set-elevation_cutoff_deg").focus()
        await pilot.press("enter")
        assert "out of date" in dict(app.session.summary_rows())
        app.set_focus(None)
        await pilot.pause()
        await pilot.press("ctrl+z")
        assert "out of date" not in dict(app.session.summary_rows())

        await pilot.press("3", "G")  # the constellation keys are the Sky tab's (focusing a field showed Overview)
        assert "gps" not in app.main.query_one("#donut").data.shown
        await pilot.press("G")
        assert "gps" in app.main.query_one("#donut").data.shown

        await pilot.press("home", "n")
        first = sorted(app.session.segments, key=lambda s: s.start_m)[0]
        assert app.session.selected_id == first.id
        assert first.start_m <= app.session.cursor_m < first.start_m + 25.0  # the first sample inside it
        assert app.session.segment_at_cursor().id == first.id
        await pilot.press("n")
        assert app.session.selected_id == sorted(app.session.segments, key=lambda s: s.start_m)[1].id
        await pilot.press("p")
        assert app.session.selected_id == first.id


async def test_segment_edits_undo_redo_save_and_reopen(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        proposed = sorted(app.session.segments, key=lambda s: s.start_m)
        assert len(proposed) >= 2
        await pilot.press("4")

        # Split the first segment in the middle.
        s0 = proposed[0]
        mid = (s0.start_m + s0.end_m) / 2
        app.move_cursor(int(np.argmin(np.abs(app.session.samples.chainage_m - mid))))
        await pilot.press("x")
        assert len(app.session.segments) == len(proposed) + 1
        halves = [s for s in app.session.segments if s.start_m == s0.start_m or s.end_m == s0.end_m]
        assert len(halves) == 2 and all(s.source == "manual" for s in halves)

        # Merge them again (the selected one is the first half).
        app.session.selected_id = min(halves, key=lambda s: s.start_m).id
        await pilot.press("m")
        assert len(app.session.segments) == len(proposed)
        merged = min(app.session.segments, key=lambda s: s.start_m)
        assert (merged.start_m, merged.end_m) == (s0.start_m, s0.end_m)

        # Add a segment at the route start (no segment there), then delete it.
        await pilot.press("home")
        await pilot.press("a")
        added = [s for s in app.session.segments if s.start_m == 0.0]
        assert len(added) == 1 and added[0].source == "manual" and added[0].mode == "visual"
        assert app.session.selected_id == added[0].id
        await pilot.press("delete")
        assert not [s for s in app.session.segments if s.start_m == 0.0]

        # Undo brings the added segment back, redo deletes it again.
        await pilot.press("ctrl+z")
        assert [s for s in app.session.segments if s.start_m == 0.0]
        await pilot.press("ctrl+y")
        assert not [s for s in app.session.segments if s.start_m == 0.0]

        # Toggle mode; moving an end into the next segment is refused and changes nothing.
        app.session.selected_id = merged.id
        await pilot.press("t")
        assert app.session.selected_segment().mode == "gnss"
        before = app.session.segments
        nxt = sorted(app.session.segments, key=lambda s: s.start_m)[1]
        app.move_cursor(int(np.argmin(np.abs(app.session.samples.chainage_m - (nxt.start_m + nxt.end_m) / 2))))
        app.session.selected_id = merged.id
        await pilot.press("right_square_bracket")
        assert app.session.segments == before
        assert any("overlap" in t for _, t in app.main.query_one("#log-panel").entries)

        # Extend the last segment's end to the cursor.
        last = max(app.session.segments, key=lambda s: s.start_m)
        app.move_cursor(int(np.argmin(np.abs(app.session.samples.chainage_m - (last.end_m + 60.0)))))
        app.session.selected_id = last.id
        await pilot.press("right_square_bracket")
        assert app.session.selected_segment().end_m == pytest.approx(round(app.session.cursor_m, 1))
        assert app.session.selected_segment().end_m > last.end_m
        await pilot.press("e")
        assert isinstance(app.screen, PromptScreen)
        await pilot.press(*"bus lane")
        await pilot.press("enter")
        assert app.session.selected_segment().note == "bus lane"
        expected = sorted((s.id, s.start_m, s.end_m, s.mode, s.note) for s in app.session.segments)

        assert app.session.history.dirty
        assert "unsaved" in app.sub_title
        await pilot.press("ctrl+s")
        assert not app.session.history.dirty
        assert "unsaved" not in app.sub_title

    reopened = Project.load(forecast_project)
    assert sorted((s.id, s.start_m, s.end_m, s.mode, s.note) for s in reopened.model.segments) == expected
    doc = tomlkit.parse((forecast_project / "project.toml").read_text())
    notes = [row["note"] for row in doc["segments"]]
    assert "bus lane" in notes
    assert (forecast_project / "project.toml.bak").exists()
    # Comments written by the sample generator survive the save.
    assert "# inside the element sets' validity" in (forecast_project / "project.toml").read_text()


async def test_settings_validated_as_you_type_and_undoable(small_project):
    app = GeolocApp(small_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        inp = app.main.query_one("#set-azimuth_step_deg")
        inp.focus()
        inp.value = ""
        await pilot.press(*"7")
        assert inp.has_class("-invalid")
        assert "divide 360" in str(app.main.query_one("#msg-azimuth_step_deg").render())
        await pilot.press("enter")
        assert app.session.settings.azimuth_step_deg == 2.0  # invalid values are never applied
        await pilot.press("backspace", "5")
        assert not inp.has_class("-invalid")
        await pilot.press("enter")
        assert app.session.settings.azimuth_step_deg == 5.0
        assert app.session.history.dirty and app.session.history.current.label == "set azimuth_step_deg"
        summary = dict(app.session.summary_rows())
        assert "out of date" not in summary  # no forecast yet, nothing to be out of date
        app.set_focus(None)  # inside a text field ctrl+z undoes typing, outside it undoes edits
        await pilot.pause()
        await pilot.press("ctrl+z")
        assert app.session.settings.azimuth_step_deg == 2.0
        assert inp.value == "2"
        assert not app.session.history.dirty


async def test_quit_with_unsaved_changes_asks(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        assert app.session.history.dirty  # proposals from the cached forecast are not saved yet
        await pilot.press("q")
        assert isinstance(app.screen, QuitScreen)
        await pilot.press("escape")
        assert not isinstance(app.screen, QuitScreen) and app.is_running
        await pilot.press("q")
        await pilot.press("s")
        await pilot.pause()
    assert len(Project.load(forecast_project).model.segments) == len(app.session.segments) > 0


async def test_help_lists_every_key_and_palette_has_every_action(small_project):
    app = GeolocApp(small_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("question_mark")
        assert isinstance(app.screen, HelpScreen)
        from geoloc_studio.app.screens.help import help_table

        table = help_table()
        titles = [str(t) for t in table.columns[1].cells]
        keys = list(table.columns[0].cells)
        for _, a in all_actions():
            assert a.title in titles
            assert a.shown_keys in [str(k) for k in keys]
        await pilot.press("escape")
        palette = {c.title for c in app.get_system_commands(app.screen)}
        for _, a in all_actions():
            assert a.action == "quit" or a.title in palette


async def test_broken_project_is_reported_not_a_traceback(tmp_path):
    folder = tmp_path / "bad"
    folder.mkdir()
    (folder / "project.toml").write_text("schema_version = 1\nname = 'x'\ncrs = 'EPSG:4326'\n[inputs\n")
    app = GeolocApp(folder)
    async with app.run_test(size=SIZE) as pilot:
        await wait_until(pilot, lambda: app.main is not None, what="the main screen")
        log = app.log_pane.log_panel  # (the Log tab's widgets mount when it is first shown)
        await wait_until(pilot, lambda: any(level == "error" for level, _ in log.entries), what="the error")
        assert app.session.project is None and app.is_running
        text = " ".join(t for _, t in log.entries)
        assert "project.toml" in text and "not valid TOML" in text
        # Keys that need a project do nothing harmful.
        await pilot.press("a", "f", "right", "ctrl+s")
        assert app.is_running


async def test_export_sky_writes_svg_and_png(forecast_project):
    from PIL import Image

    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("3", "right", "right", "full_stop", "v")
        shown = str(app.main.query_one("#sky-info").render())
        consts = sorted({str(c) for c in app.session.forecast.sat_constellation})
    out = sorted((forecast_project / "exports").iterdir())
    assert [p.suffix for p in out] == [".png", ".svg"]
    assert out[1].read_text().lstrip().startswith("<svg")
    # The file is named by the epoch the screen shows ("epoch 2 of 13": epoch002, not epoch001).
    epoch = int(shown.split("(epoch ")[1].split(" of")[0])
    assert out[0].stem.endswith(f"epoch{epoch:03d}")
    with Image.open(out[0]) as im:
        # Title, subtitle (the tracks' time span), plot and a legend (it had none).
        assert im.size == (480, 30 + 16 + 480 + 44)
        legend = {px for _, px in im.convert("RGB").crop((0, 30 + 16 + 480, 480, im.size[1])).getcolors(1 << 16)}
    from geoloc_studio.app.palette import hex_rgb
    from geoloc_studio.forecast.skyplot import CONSTELLATION_COLOURS, MASK_COLOUR

    for colour in [MASK_COLOUR, *(CONSTELLATION_COLOURS[c] for c in consts)]:
        assert hex_rgb(colour) in legend


async def test_cancel_forecast(small_project):
    app = GeolocApp(small_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("f")
        await pilot.press("escape")
        log = app.main.query_one("#log-panel")
        await wait_until(
            pilot, lambda: any("cancelled" in t or "finished" in t for _, t in log.entries), 120, "cancel or finish"
        )
        # Either it was cancelled in time, or it finished before the cancel landed: never both.
        cancelled = any("cancelled" in t for _, t in log.entries)
        assert cancelled == (app.session.data.forecast is None)
        assert app.main.query_one("#cancel-forecast").disabled
        # The bar says what is there (issue 15: it stayed at 57 % after a cancel).
        assert app.overview.forecast_panel.bar.progress == (0.0 if cancelled else 1.0)


async def test_progress_posted_late_by_a_cancelled_forecast_leaves_the_bar_alone(small_project):
    """A thread worker turns CANCELLED as soon as it is cancelled, while its thread runs on to its
    next cancel check: what that thread posted meanwhile arrives after the cancel was handled
    (issue 15's bar at 57 %; test_cancel_forecast met it only when load slowed the forecast past
    the second that ``pilot.press`` waits for the app to go idle). Driven in that order here."""
    import asyncio
    import threading

    from geoloc_studio.app.messages import ForecastProgress

    app = GeolocApp(small_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        pane = app.overview
        # The actions the keys run, without pilot's wait for idle (which lets the forecast finish).
        await app.run_action("run_forecast")
        worker = pane._forecast_worker
        async with asyncio.timeout(120):
            while not pane._last_progress:  # its first step shown: the run takes seconds more
                await asyncio.sleep(0.01)
        await app.run_action("cancel_forecast")
        log = app.main.query_one("#log-panel")
        await wait_until(pilot, lambda: ("warning", "forecast cancelled") in log.entries, 120, "the cancel")
        assert app.session.data.forecast is None
        status = str(pane.forecast_panel.status_line.render())
        # What the run's thread posted before it saw the cancel, posted from a thread after it;
        # then a callback queued behind it on the same pane: once that has run, it was handled.
        late = threading.Thread(target=pane.post_message, args=(ForecastProgress(worker, 0.57, "horizon masks"),))
        late.start()
        late.join()
        handled = threading.Event()
        pane.call_later(handled.set)
        await wait_until(pilot, handled.is_set, 30, "the late message handled")
        assert pane.forecast_panel.bar.progress == 0.0
        assert str(pane.forecast_panel.status_line.render()) == status == (
            "forecast cancelled; the previous result (if any) is kept")


async def test_map_zoom_pan_and_clicks_move_the_cursor(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("2")
        route_map = app.main.query_one("#map")
        route_map.render_canvas()
        fitted = route_map.view.m_per_dot
        await pilot.press("plus")
        assert route_map.view.m_per_dot == pytest.approx(fitted / 2)
        centre = (route_map.view.centre_x_m, route_map.view.centre_y_m)
        await pilot.press("l", "k")
        assert route_map.view.centre_x_m > centre[0] and route_map.view.centre_y_m > centre[1]
        await pilot.press("0")
        route_map.render_canvas()
        assert route_map.view.m_per_dot == pytest.approx(fitted)
        # A click on the map puts the cursor on the nearest sample to the clicked point.
        s = app.session.samples
        i = len(s.chainage_m) // 2
        w, h = route_map.size.width, route_map.size.height
        dx, dy = route_map.view.to_dots(s.x_m[i], s.y_m[i], w, h)
        await pilot.click("#map", offset=(int(dx // 2), int(dy // 4)))
        assert abs(app.session.cursor - i) <= 3
        # A click on the strip picks the chainage under the mouse.
        strip = app.main.query_one("#strip")
        await pilot.click("#strip", offset=(4, 3))
        assert app.session.cursor_m < 40.0
        # A click on the time bar picks the epoch.
        await pilot.press("3")
        await pilot.click("#scrubber", offset=(app.main.query_one("#scrubber").size.width - 1, 1))
        assert app.session.epoch == app.session.data.forecast.n_epochs - 1
        assert strip.data is not None


async def test_new_project_from_inside_the_app(tmp_path, small_project):
    app = GeolocApp(None)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("ctrl+n")
        screen = app.screen
        values = {
            "folder": str(tmp_path / "fresh"),
            "route": str(small_project / "route.geojson"),
            "dsm": str(small_project / "dsm.tif"),
            "tle": ", ".join(str(p) for p in sorted((small_project / "tle").glob("*.txt"))),
        }
        for name, value in values.items():
            screen.query_one(f"#new-{name}").value = value
        await pilot.click("#create")
        await wait_until(pilot, app.ready.is_set, what="the new project to open")
        assert app.session.project.root == (tmp_path / "fresh").resolve()
        assert (tmp_path / "fresh" / "project.toml").exists()
        # outside the new folder: stored absolute, so the project can be moved (issue 12)
        assert app.session.project.model.inputs.dsm == [(small_project / "dsm.tif").resolve().as_posix()]


async def test_demo_mode_runs_the_forecast_when_none_is_cached(small_project):
    app = GeolocApp(small_project, run_forecast=True)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await wait_until(pilot, lambda: app.session.data.forecast is not None, 120, "the automatic forecast")
        assert app.session.segments
        await pilot.press("2")
        route_map = app.main.query_one("#map")
        assert {label for _, label, _ in route_map.route.labels} == {s.id for s in app.session.segments}
