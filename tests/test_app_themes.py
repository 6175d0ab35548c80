"""Themes (issue 15 item 7): the pictures and the status line follow the theme, the theme is kept,
and every meaning keeps its own colour in a 256-colour terminal."""

from __future__ import annotations

import itertools

import numpy as np
from rich.color import Color

from app_fixtures import open_and_wait
from geoloc_studio.app.palette import DARK, LIGHT, downgraded
from geoloc_studio.app.panes.route import RoutePane
from geoloc_studio.app.panes.sky import SkyPane
from geoloc_studio.app.studio import GeolocApp
from geoloc_studio.app.user_config import UserConfig

SIZE = (160, 50)


def _luminance(style) -> float:
    c = style.bgcolor.get_truecolor()
    return (0.2126 * c.red + 0.7152 * c.green + 0.0722 * c.blue) / 255


def _luminance_rgb(c) -> float:
    return (0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]) / 255


def _mean_background_luminance(widget) -> float:
    lum = [_luminance(seg.style) for strip in widget.render_canvas() for seg in strip if seg.style and seg.style.bgcolor]
    return float(np.mean(lum))


def test_every_meaning_has_its_own_colour_also_in_256_colours():
    for palette in (DARK, LIGHT):
        meanings = palette.meanings()
        for (a, ca), (b, cb) in itertools.combinations(meanings.items(), 2):
            assert ca != cb, f"{a} and {b} share {ca}"
            assert downgraded(ca) != downgraded(cb), f"{a} and {b} look the same in 256 colours"
        # The horizon mask stays a colour (it turned into a grey beside the 'no DSM' grey).
        shown = Color.from_ansi(downgraded(palette.mask)).get_truecolor()
        assert len({shown.red, shown.green, shown.blue}) > 1


async def test_light_theme_redraws_map_strip_donut_light_and_is_kept(forecast_project, user_config_home):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("2")
        await pilot.pause()
        route = app.main.pane(RoutePane)
        dark = [_mean_background_luminance(w) for w in (route.route_map, route.strip, route.mini_donut)]
        assert max(dark) < 0.35
        app.theme = "textual-light"
        await pilot.pause()
        light = [_mean_background_luminance(w) for w in (route.route_map, route.strip, route.mini_donut)]
        assert min(light) > 0.6, light  # they used to stay dark
        await pilot.press("3")
        await pilot.pause()
        assert _mean_background_luminance(app.main.pane(SkyPane).scrubber) > 0.5
        # The status line's words are readable on its bar (yellow on a light bar was not).
        status = app.main.status
        bar = status.styles.background
        for seg in status.render_line(0):
            if seg.text.strip() and seg.style and seg.style.color:
                fg = seg.style.color.get_truecolor()
                contrast = abs((0.2126 * fg.red + 0.7152 * fg.green + 0.0722 * fg.blue) / 255
                               - (0.2126 * bar.r + 0.7152 * bar.g + 0.0722 * bar.b) / 255)
                assert contrast > 0.3, (seg.text, fg, bar)
    assert UserConfig.load()[0].theme == "textual-light"
    again = GeolocApp(forecast_project)
    async with again.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        assert again.theme == "textual-light"


async def test_time_tab_shading_and_legend_follow_the_light_theme(forecast_project, user_config_home):
    from geoloc_studio.app.panes.time import TimePane

    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        app.theme = "textual-light"
        await pilot.press("9", "n")
        fix = app.session.time_of_day().fix
        mixed = np.flatnonzero(fix.any(axis=1) & ~fix.all(axis=1))
        assert mixed.size  # a sample with a fix at some epochs only: both shades on its chart
        app.move_cursor(int(mixed[0]))
        await pilot.pause()
        pane = app.main.pane(TimePane)
        for chart in (pane.sample_chart, pane.segment_chart):
            shades = {tuple(seg.style.bgcolor.get_truecolor()) for strip in chart.render_canvas()
                      for seg in strip if seg.style and seg.style.bgcolor}
            # The fix / no-fix shading and the axes' ground are the light palette's (they stayed dark).
            assert {LIGHT.visual_shade, chart.palette.background} <= shades, shades
            assert not {DARK.gnss_shade, DARK.visual_shade, DARK.background} & shades
            assert _luminance_rgb(chart.palette.background) > 0.8
        sample_shades = {tuple(seg.style.bgcolor.get_truecolor()) for strip in pane.sample_chart.render_canvas()
                         for seg in strip if seg.style and seg.style.bgcolor}
        assert LIGHT.gnss_shade in sample_shades
        # The legend's fix / no-fix swatches are the chart's shades.
        spans = pane.legend.render().spans
        swatch = {str(s.style) for s in spans}
        assert any("#afffaf" in s for s in swatch) and any("#ffafaf" in s for s in swatch), swatch
