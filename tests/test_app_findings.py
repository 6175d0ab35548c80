"""The findings of issue 15, each reproduced with the keys it was found with (they failed before the fix)."""

from __future__ import annotations

import numpy as np
from textual.widgets import Input

from app_fixtures import open_and_wait, wait_until
from geoloc_studio.app.canvas import CellCanvas
from geoloc_studio.app.drawing import DonutData, draw_donut, short_label
from geoloc_studio.app.panes.segments import SegmentsPane
from geoloc_studio.app.panes.sky import SkyPane
from geoloc_studio.app.session import Change
from geoloc_studio.app.studio import GeolocApp
from geoloc_studio.app.widgets.settings_form import validate_field
from geoloc_studio.forecast.visibility import fix_mask
from geoloc_studio.project import ForecastSettings

SIZE = (180, 50)


async def test_a_focused_settings_field_shows_what_you_type_and_escape_leaves_it(small_project):
    app = GeolocApp(small_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("1")
        inp = app.main.query_one("#set-antenna_height_m", Input)
        await pilot.click("#set-antenna_height_m")
        await pilot.press("end", "2", "5")
        assert app.focused is inp and inp.value == "1.525"
        assert inp.content_region.height == 1  # the focus border used to take the one row
        assert inp.render_line(0).text.strip() == "1.525"
        await pilot.press("escape")
        assert app.focused is not inp and inp.value == "1.5"  # the value in use is back
        await pilot.press("a")
        assert inp.value == "1.5"


def test_settings_errors_read_as_sentences_not_pydantic():
    s = ForecastSettings()
    assert validate_field(s, "antenna_height_m", "abc")[1] == "not a number: type digits, e.g. 1.5"
    assert validate_field(s, "min_satellites", "4.5")[1] == "not a whole number: type digits, e.g. 4"
    assert "ISO 8601" in validate_field(s, "start_utc", "tomorrow")[1]
    assert validate_field(s, "step_s", "")[1] == "needs a value"
    for field in ForecastSettings.model_fields:
        _, error = validate_field(s, field, "x?")
        assert "Input should" not in error and "pydantic" not in error, (field, error)


async def test_settings_help_and_errors_wrap_instead_of_being_cut(small_project):
    app = GeolocApp(small_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("1")
        await pilot.pause()
        msg = app.main.query_one("#msg-constellations")
        text = "comma-separated: gps, galileo, glonass, beidou, qzss"
        shown = " ".join(msg.render_line(y).text.strip() for y in range(msg.size.height))
        assert shown.replace("  ", " ") == text
        # ... and all of it inside the form (a one-row label ran on past its right edge, cut off).
        assert msg.region.right <= app.main.query_one("#settings").content_region.right


async def test_f_recomputes_and_the_bar_tells_the_truth(forecast_project):
    cache = forecast_project / "cache" / "forecast.npz"
    before = cache.stat().st_mtime_ns
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        bar = app.overview.forecast_panel.bar
        assert bar.progress == 1.0  # a cached forecast is a whole one (it showed 0 %)
        await pilot.press("f")
        log = app.log_pane.log_panel
        await wait_until(pilot, lambda: any("forecast finished" in t for _, t in log.entries), 120, "the forecast")
        # The warnings `geoloc-studio forecast` prints under its table reach the log too.
        warnings = app.session.forecast.warnings
        assert warnings and all(("warning", w) in log.entries for w in warnings)
        assert any(t.endswith(f"{len(warnings)} warning(s) in the log (7)") for _, t in log.entries)
    assert cache.stat().st_mtime_ns > before  # computed again, not the cache read back


async def test_a_cached_forecasts_warnings_reach_the_log_once(forecast_project):
    # `geoloc-studio forecast` prints them under its table; a cached forecast opened in the app was silent.
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await wait_until(pilot, lambda: app.session.forecast is not None, 60, "the forecast's arrays")
        await pilot.pause()
        warnings = app.session.forecast.warnings
        texts = [t for level, t in app.log_pane.log_panel.entries if level == "warning"]
        assert warnings and all(texts.count(w) == 1 for w in warnings)
        assert any(t == f"the cached forecast has {len(warnings)} warning(s), in the log (7)"
                   for _, t in app.log_pane.log_panel.entries)


def test_galileo_satellites_without_a_prn_keep_their_own_numbers():
    labels = {short_label(n, "galileo") for n in ("GSAT0223", "GSAT0224", "GSAT0101 (PRN E11)")}
    assert labels == {"E223", "E224", "E11"}
    assert short_label("GPS BIIR-2 (PRN 05)", "gps") == "G05" and short_label("BEIDOU 3 (C01)", "beidou") == "C01"


def test_donut_labels_never_run_together():
    # Six satellites a few degrees apart at the marker epoch: their names used to merge ("E3016").
    names = [f"GSAT01{k:02d} (PRN E{10 + k})" for k in range(6)]
    az = np.array([[40.0 + 3 * k] for k in range(6)])
    el = np.array([[35.0 + 2 * (k % 2)] for k in range(6)])
    data = DonutData(np.arange(0.0, 360.0, 2.0), np.zeros(180), az, el, np.ones((6, 1), bool), names,
                     ["galileo"] * 6, 0)
    canvas = CellCanvas(60, 24)
    draw_donut(canvas, data)
    rows: dict[int, dict[int, str]] = {}
    for (row, col), (ch, _, _) in canvas._text.items():
        rows.setdefault(row, {})[col] = ch
    words = set()
    for cols in rows.values():
        line = "".join(cols.get(c, " ") for c in range(60))
        words |= set(line.replace("●", " ").replace("○", " ").split())
    labels = {short_label(n, "galileo") for n in names}
    assert {w for w in words if w.startswith("E") and w[1:].isdigit()} <= labels
    assert len(words & labels) >= 3  # most are still named


async def test_sky_counts_follow_the_toggles_and_no_fix_says_why(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        s = app.session
        f = s.forecast
        await pilot.press("3")
        sky = app.main.pane(SkyPane)
        assert "qzss" not in str(sky.toggles.render())  # the project has none
        info = str(sky.info.render())
        shown_all = int(next(line for line in info.splitlines() if line.startswith("shown")).split()[-1])
        assert shown_all == int(f.usable[s.cursor, s.epoch])
        await pilot.press("G", "R")
        info = str(sky.info.render())
        assert "gps" in info and "hidden" in info
        _, _, usable = s.sky_tracks()
        const = np.asarray(f.sat_constellation).astype(str)
        keep = np.isin(const, ["galileo", "beidou"])
        shown = int(next(line for line in info.splitlines() if line.startswith("shown")).split()[-1])
        assert shown == int((usable[:, s.epoch] & keep).sum())
        # A sample and epoch without a fix: the line says which rule fails.
        fix = fix_mask(f.usable, f.pdop, s.settings.min_satellites, s.settings.max_pdop)
        i, e = np.argwhere(~fix)[0]
        app.move_cursor(int(i))
        s.set_epoch(int(e))
        app.refresh_panes(Change.SKY)
        line = next(x for x in str(sky.info.render()).splitlines() if x.startswith("no fix now"))
        assert "needed" in line or "PDOP" in line or "geometry" in line


async def test_sky_export_is_what_the_sky_tab_shows(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("3", "right", "right", "full_stop", "full_stop", "full_stop", "v")
        s = app.session
        f = s.forecast
        first, last = s.track_span()
        e = s.epoch
    svg = next((forecast_project / "exports").glob("*.svg"))
    assert svg.name.endswith(f"epoch{e + 1:03d}.svg")  # the number the screen shows ("epoch 4 of 13")
    text = svg.read_text()
    t0 = str(f.times_utc[max(first, 0)].astype("datetime64[m]")).replace("T", " ")
    t1 = str(f.times_utc[min(last, f.n_epochs) - 1].astype("datetime64[m]")).replace("T", " ")
    assert f"tracks {t0} to {t1} UTC" in text  # the screen's +-1 h, not the whole window
    # The PNG carries the time (title and subtitle band) and the legend too (it had neither).
    from PIL import Image

    with Image.open(svg.with_suffix(".png")) as im:
        rgb = np.asarray(im.convert("RGB"))
    assert rgb.shape[:2] == (480 + 30 + 16 + 44, 480)
    assert (rgb[:46].min(axis=2) < 100).sum() > 200  # dark text in the title band
    assert (rgb[-44:].min(axis=2) < 100).sum() > 200  # and in the legend band


async def test_segments_header_follows_the_cursor_and_n_says_when_it_wraps(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("4", "n", "right", "right", "right")
        header = str(app.main.pane(SegmentsPane).header.render())
        assert f"cursor at {app.session.cursor_m:.1f} m" in header
        last = app.session.ordered_segments[-1]
        app.move_cursor(app.session.first_sample_in(last))
        await pilot.press("n")
        assert any("back to the first" in str(n.message) for n in app._notifications)


async def test_the_quit_question_is_shown_whole(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(80, 24)) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("q")
        await pilot.pause()
        label = app.screen.query_one("#quit-summary")
        shown = " ".join(label.render_line(y).text.strip() for y in range(label.size.height))
        assert shown.endswith("(the last one: segments proposed by the cached forecast).")
        assert label.region.right <= app.screen.query_one("#quit-box").content_region.right


async def test_overview_stacks_at_80_columns(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(80, 24)) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.pause()
        ov = app.overview
        assert ov.inputs.size.width >= 70  # it was 12 columns beside the settings
        button = ov.forecast_panel.run_button
        assert button.region.right <= 80 and button.region.width > 0


async def test_glonass_shows_the_slots_a_receiver_shows(forecast_project):
    # `3`: the donut named GLONASS satellites by vehicle ("R743"); a receiver shows the slot (R08).
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        s = app.session
        f = s.forecast
        glo = [k for k, c in enumerate(f.sat_constellation) if str(c) == "glonass"]
        labels = s.satellite_labels()
        by_vehicle = {str(f.sat_name[k]).split("(")[-1].rstrip(") "): labels[k] for k in glo}
        assert by_vehicle["743"] == "R08" and by_vehicle["720"] == "R19" and by_vehicle["705K"] == "R11"
        assert by_vehicle["753"] == "R753"  # a spare next to 705K: its number, not a guessed slot
        assert sorted(labels[k] for k in glo if labels[k] != "R753") == [f"R{j:02d}" for j in range(1, 25)]
        await pilot.press("3")
        await pilot.pause()
        data = s.donut_data()
        canvas = CellCanvas(110, 40)
        draw_donut(canvas, data)
        drawn = "".join(ch for ch, _, _ in canvas._text.values())
        up = [k for k in glo if data.el_deg[k, data.epoch] >= 0 and labels[k] != "R753"]
        assert up and any(labels[k] in drawn for k in up)
        assert not any(f"R{v}" in drawn for v in ("743", "720", "730", "745"))
        # The vehicle stays visible for a cross-check: the Overview's row and the export's tooltips.
        rows = dict(s.summary_rows())
        glonass = str(rows["GLONASS slots"])
        assert glonass.startswith("24 of 25 in a slot") and "R08 743" in glonass
        assert "753 keeps its number: shares R11 with 705K" in glonass
        svg = s.export_sky().read_text()
        assert "<title>R08 = COSMOS 2475 (743)</title>" in svg or "R08" not in svg
        assert any(f"<title>{labels[k]} = {f.sat_name[k]}</title>" in svg for k in up)


async def test_no_fix_with_enough_satellites_says_why_on_the_sky_and_time_tabs(forecast_project):
    # `3`: "no fix now" at an epoch with 5 usable satellites (more than min_satellites) gave no
    # reason; both tabs that say "no fix" name the failing rule, for both rules that can fail then.
    from geoloc_studio.app.panes.time import TimePane

    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        s = app.session
        f = s.forecast
        limit = float(s.settings.max_pdop)
        enough = f.usable >= s.settings.min_satellites
        cases = {"the geometry gives no PDOP": enough & ~np.isfinite(f.pdop),
                 "above the limit": enough & np.isfinite(f.pdop) & (f.pdop > limit)}
        for rule, where in cases.items():
            assert where.any(), rule  # the sample forecast has both (one clock per constellation)
            i, e = np.argwhere(where)[0]
            app.move_cursor(int(i))
            s.set_epoch(int(e))
            want = rule if rule.startswith("the") else f"PDOP {f.pdop[i, e]:.1f} above the limit {limit:g}"
            await pilot.press("3")
            app.refresh_panes(Change.SKY)
            await pilot.pause()
            sky = str(app.main.pane(SkyPane).info.render()).splitlines()
            assert f"no fix now: {want}" in sky
            await pilot.press("9")
            app.refresh_panes(Change.SKY)
            await pilot.pause()
            assert f"no fix ({want})" in str(app.main.pane(TimePane).sample_head.render())


async def test_the_sky_tab_keys_each_constellation_to_its_track_colour(forecast_project):
    # `3`: there was no constellation colour key; the side panel now gives each of the project's
    # constellations its toggle key and a swatch in its track colour (the donut's palette).
    from geoloc_studio.app.palette import rgb_hex

    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("3")
        await pilot.pause()
        sky = app.main.pane(SkyPane)
        markup = sky.toggles.content
        palette = sky.donut.palette
        for name, key in (("gps", "G"), ("galileo", "E"), ("glonass", "R"), ("beidou", "C")):
            assert f"[bold]{key}[/]" in markup and f"[{rgb_hex(palette.constellation(name))}]●━[/] {name}" in markup
        assert len({rgb_hex(palette.constellation(n)) for n in ("gps", "galileo", "glonass", "beidou")}) == 4
async def test_the_status_line_keeps_every_fact_at_80_columns(forecast_project):
    # At 80 columns with unsaved changes and the cursor past 1 km, "selected seg-001" ran off the edge.
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(80, 24)) as pilot:
        await open_and_wait(pilot, checks=False)
        s = app.session
        app.move_cursor(len(s.samples.chainage_m) - 1)
        await pilot.pause()
        assert s.dirty and s.selected_segment() is not None
        shown = app.main.status.render_line(0).text
        for fact in (s.project.model.name, "unsaved", f"{s.cursor_m:.1f} m", s.selected_segment().id):
            assert fact in shown, (fact, shown)
    # Wide, the whole sentence; narrower than any wording, the name gives way, never the facts.
    from geoloc_studio.app.screens.main import status_line

    wide = status_line("urban_canyon", True, 3103.0, "seg-001", 158).plain
    assert wide == "urban_canyon  ● unsaved changes (ctrl+s saves)   cursor 3103.0 m   selected seg-001"
    narrow = status_line("a_project_with_a_very_long_name_indeed", True, 12345.6, "seg-123", 50)
    assert narrow.cell_length <= 50 and narrow.plain.endswith("12345.6 m  seg-123") and "…" in narrow.plain


async def test_the_glonass_row_never_splits_a_slot_from_its_vehicle(forecast_project):
    # At 80 columns the Overview's GLONASS row wrapped as words: "R12" ended one line, "758" began the next.
    import re

    app = GeolocApp(forecast_project)
    async with app.run_test(size=(80, 24)) as pilot:
        await open_and_wait(pilot, checks=False)
        box = app.overview.forecast_panel.summary_box
        box.scroll_visible(animate=False, top=True)
        await pilot.pause()
        lines = [box.render_line(y).text.rstrip() for y in range(box.size.height)]
        text = "\n".join(lines)
        assert "GLONASS slots" in text
        pairs = re.findall(r"R\d\d [0-9K]+", str(app.session.glonass_summary()))
        assert len(pairs) == 24
        for pair in pairs:
            assert any(pair in line for line in lines), pair
        assert not any(re.search(r"\bR\d\d$", line) for line in lines), text


async def test_the_add_drive_fields_show_their_whole_hint(forecast_project):
    # `5`: the fields' hints were cut ("name (default: file name", at 80 columns "add a drive: path of an").
    from geoloc_studio.app.panes.drives import DrivesPane

    for size in ((80, 24), (180, 50)):
        app = GeolocApp(forecast_project)
        async with app.run_test(size=size) as pilot:
            await open_and_wait(pilot, checks=False)
            await pilot.press("5")
            await pilot.pause()
            panel = app.main.pane(DrivesPane).panel
            for field in (panel.add_path, panel.add_name):
                assert len(field.placeholder) <= field.content_region.width, (size, field.placeholder, field.content_region)


async def test_the_drives_tab_first_shown_after_the_read_says_it_is_done(forecast_project):
    # `5` once the drives were read (in the background, from the Overview): the tab said
    # "reading the drives ... 0%" over the table of the drives it had read.
    from geoloc_studio.app.panes.drives import DrivesPane
    from test_app_drives_jobs import _with_drives, open_on_drives_tab

    _with_drives(forecast_project)  # one readable drive, one missing
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(160, 50)) as pilot:
        await open_on_drives_tab(pilot)
        panel = app.main.pane(DrivesPane).panel
        assert str(panel.status_line.render()) == "1 of 2 drive(s) missing or unreadable"
        assert panel.bar.progress is None or panel.bar.progress >= 1.0


async def test_the_footer_keys_are_not_cut_at_80_columns(forecast_project):
    # `4` at 80 columns: the footer's last keys ran under the palette key ("f Fore▏^p palette").
    from geoloc_studio.app.screens.main import StudioFooter

    async def shown_keys(app, key: str) -> tuple[list, tuple]:
        await pilot.press(key)
        await pilot.pause()
        await pilot.pause()
        *keys, palette = app.screen.query_one(StudioFooter).placed()
        assert palette[0].action == "command_palette" and palette[2] == app.size.width
        return keys, palette

    app = GeolocApp(forecast_project)
    async with app.run_test(size=(80, 24)) as pilot:
        await open_and_wait(pilot, checks=False)
        for key in ("4", "8", "9", "1"):
            keys, palette = await shown_keys(app, key)
            assert all(right <= palette[1] for _, _, right in keys), (key, keys)
            pane = app.main.active_pane()
            own = {a.action for a in pane.actions() if a.footer}
            assert own <= {k.action for k, _, _ in keys}, key  # the tab's own keys stay
            assert {"save", "quit", "help"} <= {k.action for k, _, _ in keys}
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(160, 50)) as pilot:
        await open_and_wait(pilot, checks=False)
        keys, _ = await shown_keys(app, "4")
        assert {"undo", "redo", "run_forecast"} <= {k.action for k, _, _ in keys}  # wide, nothing gives way


async def test_every_tab_is_readable_at_80_columns(forecast_project):
    from geoloc_studio.app.panes import PANES

    app = GeolocApp(forecast_project)
    async with app.run_test(size=(80, 24)) as pilot:
        await open_and_wait(pilot, checks=False)
        for key in ("1", "9", "4"):
            await pilot.press(key)
            await pilot.pause()
            bar = app.main.tab_bar
            assert bar.region.x == 0 and bar.region.width == 80  # the bar does not scroll: it draws every label
            shown = {tab: (label, x0, x1) for tab, label, x0, x1 in bar.placed()}
            for pane in PANES:
                label, x0, x1 = shown[pane.TAB]
                assert x0 >= 0 and x1 <= 80, (pane.TAB, x0, x1)
                assert pane.KEY in label  # every tab keeps its key
                assert app.screen.get_widget_at(x0 + 1, bar.region.y)[0] is bar
            active = app.main.active_pane()
            assert active.LABEL in shown[active.TAB][0]  # the shown one keeps its name
            label, x0, _ = shown[active.TAB]
            assert bar.render().plain.splitlines()[0][x0:x0 + len(label) + 2] == f" {label} "  # drawn, whole
    # Wide, the labels stay as they were.
    async with GeolocApp(forecast_project).run_test(size=(160, 50)) as pilot:
        await open_and_wait(pilot, checks=False)
        assert pilot.app.main.tab_bar.placed()[0][:2] == ("overview", "Overview [1]")


def test_tab_labels_shorten_only_as_far_as_the_width_needs():
    from geoloc_studio.app.panes import PANES
    from geoloc_studio.app.screens.main import TAB_PADDING, tab_labels

    def width(labels):
        return sum(len(t) + TAB_PADDING for t in labels)

    wide = tab_labels(PANES, 200, "sky")
    assert wide[0] == "Overview [1]"
    mid = tab_labels(PANES, width(wide) - 1, "sky")
    assert mid[0] == "1 Overview" and width(mid) < width(wide)
    narrow = tab_labels(PANES, width(mid) - 1, "sky")
    assert narrow[2] == "3 Sky" and narrow[0] == "1" and width(narrow) < width(mid)
    assert tab_labels(PANES, 10, "sky") == narrow  # narrower still: the keys only, the bar scrolls


async def test_notifications_show_brackets_as_written(small_project):
    from textual.widgets._toast import Toast

    # "[network]" and "bbox = [xmin, ...]" were read as markup tags: the toast said "has no  section"
    app = GeolocApp(small_project)
    async with app.run_test(size=SIZE, notifications=True) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("6")
        await pilot.press("N")
        await wait_until(pilot, lambda: app.screen.query(Toast))
        text = " ".join(str(t.render()) for t in app.screen.query(Toast))
    assert "has no [network] section (e.g. path = " in text, text


def test_every_action_reads_the_same_as_markup_in_the_palette_and_help():
    from textual.content import Content

    from geoloc_studio.app.panes import all_actions

    # the command palette reads a command's title and help as markup: "[network]" vanished there
    for _, a in all_actions():
        for text in (a.title, f"keys: {a.shown_keys}"):
            assert Content.from_markup(text).plain == text, text
