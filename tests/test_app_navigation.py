"""Navigation (issue 15, item 6): g to a chainage or segment, / through the segment notes, dragging
the route map, and a Log with times that re-wraps and is searchable."""

from __future__ import annotations

import re

import numpy as np
import pytest

from app_fixtures import open_and_wait
from geoloc_studio.app import edits
from geoloc_studio.app.studio import GeolocApp
from geoloc_studio.errors import GeolocError
from geoloc_studio.forecast.segments import find_segment, search_notes
from geoloc_studio.project.model import Segment
from geoloc_studio.route.chainage import parse_chainage_m

SIZE = (160, 50)


@pytest.mark.parametrize(("text", "metres"), [
    ("1250", 1250.0), ("1250 m", 1250.0), ("1.25km", 1250.0), ("1.25 KM", 1250.0), ("1,250", 1250.0),
    (" 0 ", 0.0), (".5km", 500.0), ("3103", 3103.0),
])
def test_chainages_people_type(text, metres):
    assert parse_chainage_m(text, 3103.0) == metres


@pytest.mark.parametrize(("text", "says"), [
    ("12x", "is not a chainage"), ("-5", "is not a chainage"), ("", "is not a chainage"),
    ("1.25 miles", "is not a chainage"), ("3104", "past the route's end: the route is 3,103 m long"),
])
def test_what_is_not_a_chainage_is_said(text, says):
    with pytest.raises(GeolocError, match=re.escape(says)):
        parse_chainage_m(text, 3103.0)


def _segs():
    return [Segment(id="seg-001", start_m=100, end_m=200, note="Bridge over the canal"),
            Segment(id="seg-002", start_m=300, end_m=400, note="tunnel, no GNSS"),
            Segment(id="seg-010", start_m=500, end_m=600, note="under the bridge again")]


def test_segment_ids_and_note_search():
    segs = _segs()
    assert find_segment(segs, "SEG-002").id == "seg-002"
    assert find_segment(segs, "seg-2").id == "seg-002" and find_segment(segs, "seg10").id == "seg-010"
    assert find_segment(segs, "seg-003") is None and find_segment(segs, "2") is None  # a bare number is a chainage
    assert [s.id for s in search_notes(segs, "BRIDGE")] == ["seg-001", "seg-010"]
    assert [s.id for s in search_notes(segs, "seg-00")] == ["seg-001", "seg-002"]
    assert search_notes(segs, "  ") == []


async def _answer(pilot, key: str, text: str) -> None:
    from geoloc_studio.app.screens.prompt import PromptScreen

    await pilot.press(key)
    await pilot.pause()
    screen = pilot.app.screen
    assert isinstance(screen, PromptScreen)
    field = screen.query_one("#prompt-input")
    field.value = text
    await pilot.press("enter")
    await pilot.pause()


async def test_g_goes_to_a_chainage_or_a_segment_and_says_why_not(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        s = app.session
        ch = s.samples.chainage_m
        await pilot.press("2")
        await _answer(pilot, "g", "1.25km")
        assert s.cursor == int(np.argmin(np.abs(ch - 1250)))
        assert app.main.pane_for_tab("route").route_map.route.cursor == s.cursor  # the map followed
        second = s.ordered_segments[1]
        await _answer(pilot, "g", second.id.upper())
        assert s.selected_id == second.id and second.start_m <= s.cursor_m <= second.end_m
        before = s.cursor
        app.clear_notifications()
        await _answer(pilot, "g", "99 km")
        assert s.cursor == before
        assert any("past the route's end" in n.message for n in app._notifications)
        await _answer(pilot, "g", "seg-099")
        assert s.cursor == before
        assert any("no segment 'seg-099': the segments are seg-001" in n.message for n in app._notifications)
        await pilot.press("3")  # the Sky tab has it too (every route-cursor tab)
        await _answer(pilot, "g", "0")
        assert s.cursor == 0


async def test_slash_finds_the_next_note_and_goes_round(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        s = app.session
        segs = s.ordered_segments
        assert len(segs) >= 2
        new = edits.set_note(s.segments, segs[0].id, "under the Rail bridge")
        new = edits.set_note(new, segs[-1].id, "bridge, then the square")
        app.refresh_panes(s.edit("notes", new))
        await pilot.press("4")
        await _answer(pilot, "slash", "bridge")
        assert s.selected_id == segs[0].id  # the first match after the cursor at the start
        await pilot.press("slash")
        await pilot.pause()
        assert app.screen.query_one("#prompt-input").value == "bridge"  # offered again
        await pilot.press("enter")
        await pilot.pause()
        assert s.selected_id == segs[-1].id
        app.clear_notifications()
        await _answer(pilot, "slash", "bridge")
        assert s.selected_id == segs[0].id  # round to the first
        assert any("back to the first" in n.message for n in app._notifications)
        await _answer(pilot, "slash", "viaduct")
        assert s.selected_id == segs[0].id
        assert any("no segment note (or id) contains 'viaduct'" in n.message for n in app._notifications)


async def test_dragging_the_map_pans_it_and_a_plain_click_still_moves_the_cursor(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("2")
        route_map = app.main.pane_for_tab("route").route_map
        await pilot.pause()
        view = route_map.view
        x0, y0, m = view.centre_x_m, view.centre_y_m, view.m_per_dot
        cursor = app.session.cursor
        await pilot.mouse_down(route_map, offset=(40, 20))
        await pilot.hover(route_map, offset=(50, 23))
        await pilot.mouse_up(route_map, offset=(50, 23))
        await pilot.pause()
        # The ground under the pointer moved with it: 10 cells right and 3 down.
        assert view.centre_x_m == pytest.approx(x0 - 10 * 2 * m)
        assert view.centre_y_m == pytest.approx(y0 + 3 * 4 * m)
        assert app.session.cursor == cursor  # a drag is not a click
        await pilot.click(route_map, offset=(60, 25))
        w, h = route_map.size.width, route_map.size.height
        x_m = view.centre_x_m + ((60 + 0.5) * 2 - w) * m
        y_m = view.centre_y_m - ((25 + 0.5) * 4 - 2 * h) * m
        s = app.session.samples
        assert app.session.cursor == int(np.argmin(np.hypot(s.x_m - x_m, s.y_m - y_m)))


_STAMPED = re.compile(r"^\d\d:\d\d:\d\d (info|warning|error|done|detail) ")


def _lines(panel) -> list[str]:
    return [strip.text.rstrip() for strip in panel.lines]


async def test_log_entries_written_while_another_tab_shows_use_the_full_width(forecast_project):
    # Written while the Log tab was hidden, entries were wrapped at RichLog's min_width: the
    # text column 3 characters wide ("for" / "eca" / "st" for "forecast started").
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("7")
        await pilot.pause()
        await pilot.press("2")
        await pilot.pause()
        app.report("info", "forecast started while the route showed", notify=False)
        await pilot.pause()
        await pilot.press("7")
        await pilot.pause()
        rows = [x for x in _lines(app.log_pane.log_panel) if x]
        assert any(x.endswith("info    forecast started while the route showed") for x in rows), rows[-6:]


async def test_log_lines_have_times_rewrap_on_resize_and_filter(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        long = "a long message " * 12 + "END"
        app.report("info", long, notify=False)
        app.report("warning", "the DSM tile dsm.tif ends 200 m short of the route", notify=False)
        await pilot.press("7")
        await pilot.pause()
        panel = app.log_pane.log_panel
        rows = [x for x in _lines(panel) if x]
        starts = [x for x in rows if not x.startswith(" ")]
        assert starts and all(_STAMPED.match(x) for x in starts)  # every entry starts with its time
        assert len(starts) == len(panel.entries)
        wide = len(_lines(panel))
        await pilot.resize_terminal(80, 24)
        await pilot.pause()
        narrow = _lines(panel)
        assert len(narrow) > wide  # re-wrapped to the new width
        assert max(len(x) for x in narrow) <= panel.scrollable_content_region.width
        # A wrapped line starts under the text, not under the time.
        i = next(k for k, x in enumerate(narrow) if "a long message" in x)
        assert narrow[i + 1].startswith(" " * 17) and "END" in " ".join(narrow[i:i + 4])
        await pilot.press("slash")
        await pilot.pause()
        assert app.focused is app.log_pane.search_input
        await pilot.press(*"dsm.TIF")
        await pilot.pause()
        assert panel.matching() == [len(panel.entries) - 1]
        assert len([x for x in _lines(panel) if x and not x.startswith(" ")]) == 1
        assert "1 of" in str(app.log_pane.search_line.render())
        await pilot.press("enter", "escape")  # back to the log, then every entry again
        await pilot.pause()
        assert panel.query == "" and len(panel.matching()) == len(panel.entries)
        assert not app.log_pane.search_input.display
