"""The findings of issue 15, each reproduced with the keys it was found with (they failed before the fix)."""

from __future__ import annotations

from textual.widgets import Input

from geoloc_studio.app.studio import GeolocApp
from geoloc_studio.app.widgets.settings_form import validate_field
from geoloc_studio.project import ForecastSettings
from app_fixtures import forecast_project, open_and_wait, small_project, wait_until  # noqa: F401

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
