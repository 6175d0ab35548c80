"""The Time tab (issue 15, item 2): the cursor sample and the selected segment over the forecast window."""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from PIL import Image

from app_fixtures import open_and_wait
from geoloc_studio.app.canvas import CellCanvas
from geoloc_studio.app.drawing import constellation_rgb
from geoloc_studio.app.palette import DARK, LIGHT
from geoloc_studio.app.studio import GeolocApp
from geoloc_studio.app.time_drawing import (
    LEFT_COLS,
    SampleChart,
    SegmentChart,
    column_of,
    draw_sample_chart,
    draw_segment_chart,
    epoch_at,
    plot_width,
)
from geoloc_studio.forecast.timeofday import SampleSeries, SegmentSeries

SIZE = (160, 50)
TIMES = np.arange(np.datetime64("2022-02-04T06:00"), np.datetime64("2022-02-04T10:00"), np.timedelta64(30, "m")).astype(
    "datetime64[s]")  # 8 epochs


def _series() -> SampleSeries:
    usable = np.array([[4, 4, 4, 4, 1, 1, 4, 4], [4, 4, 4, 4, 1, 1, 4, 4]], dtype=np.int16)  # gps, galileo
    pdop = np.array([1.5, 1.5, 2, 2, np.inf, np.inf, 3, 3])
    fix = usable.sum(axis=0) >= 4
    return SampleSeries(100.0, TIMES, ("gps", "galileo"), usable, pdop, fix, 4, 6.0)


@pytest.mark.parametrize("palette", [DARK, LIGHT], ids=["dark", "light"])
def test_sample_chart_stacks_the_constellations_and_shades_no_fix(palette):
    # 8 plot columns: one epoch each.
    canvas = CellCanvas(LEFT_COLS + 8 + 5, 11)
    draw_sample_chart(canvas, SampleChart(_series(), epoch=0), palette)
    px_h = 2 * 10  # 10 plot rows of 2 fill pixels
    gps, gal = constellation_rgb("gps", palette), constellation_rgb("galileo", palette)
    for c, (n_each, fix) in enumerate([(4, True)] * 4 + [(1, False)] * 2 + [(4, True)] * 2):
        col = canvas.fill[:px_h, LEFT_COLS + c]
        ymax = 10.0  # 8 usable at most -> rounded up to 10
        assert (col == gps).all(axis=1).sum() == round(n_each / ymax * px_h)
        assert (col == gal).all(axis=1).sum() == round(2 * n_each / ymax * px_h) - round(n_each / ymax * px_h)
        # The fix / no-fix shading is the theme's GNSS / visual shade (it was a fixed dark green / red).
        assert tuple(col[0]) == (palette.gnss_shade if fix else palette.visual_shade)
    assert (canvas.fill[:, :LEFT_COLS] == palette.background).all()  # the axes stand on the theme's background
    text = canvas.plain()
    assert "UTC 06:00" in text.splitlines()[-1]  # the time axis (one label fits 8 columns)
    assert text.splitlines()[0][LEFT_COLS] == "▼"  # the marker on epoch 0


@pytest.mark.parametrize("palette", [DARK, LIGHT], ids=["dark", "light"])
def test_segment_chart_fills_the_share_and_marks_the_best_window(palette):
    share = np.array([0.0, 0.5, 1.0, 1.0, 1.0, 0.2, 1.0, 0.0])
    canvas = CellCanvas(LEFT_COLS + 8 + 5, 11)
    draw_segment_chart(canvas, SegmentChart(SegmentSeries(0.0, 50.0, TIMES, share, 10), epoch=7, label="seg-001"),
                       palette)
    px_h = 20
    for c, v in enumerate(share):
        col = canvas.fill[:px_h, LEFT_COLS + c]
        assert (col == palette.gnss_shade_sel).all(axis=1).sum() == round(v * px_h)
        assert (col == palette.visual_shade).all(axis=1).sum() == px_h - round(v * px_h)
    top = canvas.plain().splitlines()[0]
    assert top[LEFT_COLS + 2] == "├" and top[LEFT_COLS + 4] == "┤"  # epochs 2-4, the longest full run


def test_a_click_maps_back_to_its_epoch():
    w = LEFT_COLS + 100 + 5
    assert plot_width(w) == 100
    for n in (289, 60, 13):
        # The epoch picked in a column is drawn in that column (the marker lands where you clicked).
        assert all(column_of(epoch_at(LEFT_COLS + c, w, n), n, 100) == LEFT_COLS + c
                   for c in range(100) if n >= 100)
        assert epoch_at(0, w, n) == 0 and epoch_at(w - 1, w, n) == n - 1  # the axes clamp


async def test_time_tab_follows_the_cursor_the_segment_and_the_marker(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        s, f = app.session, app.session.forecast
        await pilot.press("9")
        pane = app.main.active_pane()
        assert pane.TAB == "time" and app.focused is pane.sample_chart
        await pilot.press("n")  # the first segment
        seg = s.selected_segment()
        assert seg is not None and seg.start_m <= s.cursor_m <= seg.end_m
        chart = pane.sample_chart.chart
        np.testing.assert_array_equal(chart.series.total, f.usable[s.cursor])
        np.testing.assert_array_equal(chart.series.pdop, f.pdop[s.cursor])
        assert f"cursor {s.cursor_m:.0f} m" in str(pane.sample_head.render())
        seg_chart = pane.segment_chart.chart
        assert seg_chart.label == seg.id and (seg_chart.series.start_m, seg_chart.series.end_m) == (seg.start_m, seg.end_m)
        assert seg.id in str(pane.segment_head.render())
        tod = s.time_of_day()
        await pilot.press("right", "right", "full_stop", "full_stop")
        assert s.epoch == 2 and pane.sample_chart.chart.epoch == 2 and pane.segment_chart.chart.epoch == 2
        np.testing.assert_array_equal(pane.sample_chart.chart.series.total, f.usable[s.cursor])
        assert s.time_of_day() is tod  # computed once per forecast, not per key
        # A click on the chart moves the time marker to the epoch under it.
        x = LEFT_COLS + plot_width(pane.sample_chart.size.width) // 2
        await pilot.click(pane.sample_chart, offset=(x, 3))
        assert s.epoch == epoch_at(x, pane.sample_chart.size.width, f.n_epochs) > 2
        # A stricter fix rule (an undoable settings edit) recomputes the series once.
        app.refresh_panes(s.set_settings(s.settings.model_copy(update={"min_satellites": 99}), "min_satellites"))
        await pilot.pause()
        assert s.time_of_day() is not tod and not s.time_of_day().fix.any()
        assert "no fix" in str(pane.sample_head.render())


async def test_time_tab_export_carries_the_axis_the_legend_and_the_names(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("9", "n", "full_stop")
        seg = app.session.selected_segment()
        await pilot.press("v")
        await pilot.pause()
        svg_path = next((forecast_project / "exports").glob("time_*.svg"))
        assert svg_path.name == f"time_{app.session.cursor_m:06.0f}m_{seg.id}.svg"
        texts = [t.text for t in ET.parse(svg_path).getroot().iter("{http://www.w3.org/2000/svg}text")]
        joined = " | ".join(texts)
        assert "urban_canyon" in joined and seg.id in joined
        assert {"06:00", "08:00", "12:00"} <= set(texts)  # the time axis
        assert {"GPS", "Galileo", "GLONASS", "BeiDou", "fix", "no fix", "PDOP"} <= set(texts)  # the legend
        assert "06:30 UTC (the app's time marker)" in texts  # epoch 1 of a 30 min window from 06:00
        png = Image.open(io.BytesIO(svg_path.with_suffix(".png").read_bytes()))
        assert png.size[0] == 960 and png.size[1] > 400
        assert any("exported exports/time_" in text for _, text in app.log_pane.log_panel.entries)


async def test_keys_on_other_tabs_leave_the_time_tab_for_when_it_is_shown(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        pane = app.main.pane_for_tab("time")
        await pilot.press("2", "right", "right", "right")
        assert pane.sample_chart.chart is None  # never drawn: the Route tab's keys did not pay for it
        await pilot.press("9")
        await pilot.pause()
        assert pane.sample_chart.chart.series.chainage_m == app.session.cursor_m
        await pilot.press("2", "n", "9")
        await pilot.pause()
        assert pane.sample_chart.chart.series.chainage_m == app.session.cursor_m
        assert pane.segment_chart.chart.label == app.session.selected_id
