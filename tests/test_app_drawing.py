"""The terminal pictures (canvas, map, strip, donut) and the report sky plot, without a terminal."""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from geoloc_studio.app.canvas import CellCanvas, nice_length
from geoloc_studio.app.drawing import (
    MASK,
    MODE_GNSS,
    MODE_UNKNOWN,
    MODE_VISUAL,
    SKY,
    UNKNOWN_SKY,
    DonutData,
    MapView,
    Raster,
    RouteLayer,
    StripData,
    donut_geometry,
    draw_donut,
    draw_map,
    draw_strip,
    short_label,
)
from geoloc_studio.app.palette import DARK
from geoloc_studio.forecast.skyplot import SkyTrack, polar_xy, skyplot_png, skyplot_svg


def test_braille_bits_follow_the_unicode_layout():
    c = CellCanvas(1, 1)
    ink = c.ink((255, 0, 0))
    c.points(np.array([0.5]), np.array([0.5]), ink)  # top-left dot
    assert c.plain() == "⠁"
    c.points(np.array([1.5]), np.array([3.5]), ink)  # bottom-right dot
    assert c.plain() == chr(0x2800 + 0x01 + 0x80)


def test_fill_pixels_are_half_blocks_and_text_wins():
    c = CellCanvas(3, 1, background=(0, 0, 0))
    c.fill[0, 1] = (255, 255, 255)  # upper half of the middle cell
    c.text(0, 2, "N", (255, 255, 255))
    assert c.plain() == " ▀N"


def test_later_inks_win_inside_a_cell():
    c = CellCanvas(1, 1)
    low, high = c.ink((0, 255, 0)), c.ink((255, 0, 0))
    c.points(np.array([0.2, 1.2]), np.array([0.2, 0.2]), np.array([high, low]))
    (seg,) = c.lines()[0]
    assert seg.style.color.triplet == (255, 0, 0)


def test_dashed_line_leaves_gaps_and_nan_breaks_lines():
    solid, dashed = CellCanvas(20, 1), CellCanvas(20, 1)
    solid.hline(1.0, 0, 39, solid.ink((1, 1, 1)))
    dashed.hline(1.0, 0, 39, dashed.ink((1, 1, 1)), dash=3)
    assert 0 < (dashed.dots > 0).sum() < (solid.dots > 0).sum()
    broken = CellCanvas(20, 1)
    broken.polyline(np.array([0.0, 10.0, np.nan, 30.0, 39.0]), np.ones(5), broken.ink((1, 1, 1)))
    assert not broken.dots[1, 12:29].any() and broken.dots[1, :10].all()


def test_nice_length():
    assert [nice_length(v) for v in (1, 3, 7, 180, 999)] == [1, 2, 5, 100, 500]


def _donut(h_deg=None, **kw):
    az = np.arange(0.0, 360.0, 2.0)
    hz = np.zeros_like(az) if h_deg is None else h_deg
    return DonutData(az, hz, **kw)


def test_donut_is_round_in_dots_despite_two_to_one_cells():
    c = CellCanvas(60, 25)
    draw_donut(c, _donut())
    _cx, _cy, r = donut_geometry(60, 25)
    # The rim is drawn in the brightest ink registered second ("rim").
    ys, xs = np.nonzero(c.dots == 2)
    width_dots = xs.max() - xs.min()
    height_dots = ys.max() - ys.min()
    assert width_dots == pytest.approx(2 * r, abs=2)
    assert height_dots == pytest.approx(2 * r, abs=2)
    # ...which on screen is twice as many cells wide as tall: a circle, not an ellipse.
    assert (xs.max() // 2 - xs.min() // 2) == pytest.approx(2 * (ys.max() // 4 - ys.min() // 4), abs=2)


def test_donut_north_up_east_right_and_mask_filled():
    az = np.arange(0.0, 360.0, 2.0)
    hz = np.where((az > 60) & (az < 120), 60.0, 5.0)  # a tall building due east
    hz[(az > 240) & (az < 300)] = np.nan  # no DSM due west
    track_az = np.array([[90.0, 90.0], [0.0, 0.0]])
    track_el = np.array([[30.0, 30.0], [45.0, 45.0]])
    usable = np.array([[False, False], [True, True]])
    c = CellCanvas(60, 25)
    draw_donut(c, DonutData(az, hz, track_az, track_el, usable, ["E01 (PRN E01)", "GPS (PRN 07)"], ["galileo", "gps"], 0))
    cx, cy, r = donut_geometry(60, 25)
    # Fill pixel (2x2 dots) just inside the rim due east is masked, due west unknown, north sky.
    east = c.fill[int(cy // 2), int((cx + 0.7 * r) // 2)]
    west = c.fill[int(cy // 2), int((cx - 0.7 * r) // 2)]
    north = c.fill[int((cy - 0.7 * r) // 2), int(cx // 2)]
    assert tuple(east) == MASK and tuple(west) == UNKNOWN_SKY and tuple(north) == SKY
    text = c.plain().splitlines()
    # The blocked satellite east of the zenith, the usable one north of it, with their labels.
    row_e = int(cy // 4)
    assert "○E01" in text[row_e][int(cx // 2) :]
    row_n = int((cy - r * 45 / 90) // 4)
    assert "●G07" in text[row_n]
    assert text[0].strip() == "N"


def test_short_labels():
    assert short_label("GPS BIIR-2  (PRN 13)", "gps") == "G13"
    assert short_label("GSAT0101 (GALILEO-PRN E11)", "galileo") == "E11"
    assert short_label("BEIDOU-3 M1 (C19)", "beidou") == "C19"
    assert short_label("COSMOS 2433 (720)", "glonass") == "R720"


def test_map_draws_route_by_mode_over_the_dsm_with_scale_bar():
    heights = np.zeros((100, 100), np.float32)
    heights[40:60, 40:60] = 30.0  # one 30 m building in the middle
    raster = Raster(heights, 0.0, 100.0, 1.0)
    x = np.linspace(5, 95, 19)
    y = np.full_like(x, 20.0)
    mode = np.where(x < 35, MODE_GNSS, np.where(x < 65, MODE_VISUAL, MODE_UNKNOWN))
    route = RouteLayer(x, y, x - 5, mode, cursor=0)
    c = CellCanvas(50, 25)
    view = MapView()
    view.fit(0, 0, 100, 100, 50, 25)
    draw_map(c, view, raster, route)
    # The building is brighter than open ground; north is up (the building row is above the route).
    bx, by = view.to_dots(np.array([50.0]), np.array([50.0]), 50, 25)
    gx, gy = view.to_dots(np.array([10.0]), np.array([90.0]), 50, 25)
    assert c.fill[int(by[0] // 2), int(bx[0] // 2)].sum() > c.fill[int(gy[0] // 2), int(gx[0] // 2)].sum()
    _, ry = view.to_dots(x, y, 50, 25)
    assert ry[0] > by[0]
    lines = c.lines()
    colours = {seg.style.color.triplet for row in lines for seg in row if seg.style and seg.style.color and seg.text.strip("▀ ")}
    assert DARK.gnss in colours and DARK.visual in colours and DARK.unknown in colours
    assert "m" in c.plain().splitlines()[-1] and "├" in c.plain().splitlines()[-1]
    assert "▲N" in c.plain().splitlines()[0]


def test_strip_marks_min_line_segments_and_cursor():
    ch = np.arange(0.0, 500.0, 5.0)
    worst = np.where((ch > 200) & (ch < 300), 2, 8)
    data = StripData(ch, worst, worst + 3.0, 4, [(200.0, 300.0, "visual")], cursor_m=100.0)
    c = CellCanvas(60, 8)
    draw_strip(c, data)
    text = c.plain().splitlines()
    assert text[-1].lstrip().startswith("m") and "100" in text[-1]
    # The visual segment is shaded in the plot rows.
    col = 4 + int(250 / 495 * 56)
    assert tuple(c.fill[2, col]) == DARK.visual_shade
    assert tuple(c.fill[2, 4 + 2]) != DARK.visual_shade


def _tracks():
    t = np.arange(20)
    return [
        SkyTrack("G01", "gps", np.full(20, 90.0), 20 + t * 2.0, t > 5),
        SkyTrack("E02", "galileo", (t * 9.0) % 360, np.full(20, 45.0), np.ones(20, bool)),
    ]


def test_skyplot_svg_is_valid_and_marks_the_epoch():
    az = np.arange(0.0, 360.0, 2.0)
    hz = np.full(az.shape, 15.0)
    hz[:10] = np.nan
    svg = skyplot_svg(az, hz, _tracks(), marker_index=3, cutoff_deg=10, title="t", size_px=400)
    root = ET.fromstring(svg)
    ns = "{http://www.w3.org/2000/svg}"
    texts = [e.text for e in root.iter(f"{ns}text")]
    assert {"N", "E", "S", "W", "G01", "E02", "30°", "60°"} <= set(texts)
    assert root.find(f"{ns}polygon") is not None  # the visible-sky outline over the mask
    assert any(e.get("fill") == "#c7c7c7" for e in root.iter(f"{ns}path"))  # the unknown wedge
    dashed = [e for e in root.iter(f"{ns}polyline") if e.get("stroke-dasharray")]
    solid = [e for e in root.iter(f"{ns}polyline") if not e.get("stroke-dasharray")]
    assert dashed and solid  # G01 is blocked first, usable later


def test_polar_projection_convention():
    x, y = polar_xy(np.array([0.0, 90.0, 0.0]), np.array([0.0, 0.0, 90.0]), 100.0)
    np.testing.assert_allclose(x, [0, 100, 0], atol=1e-9)
    np.testing.assert_allclose(y, [-100, 0, 0], atol=1e-9)  # north is up (negative y)


def test_skyplot_png_decodes():
    from PIL import Image

    az = np.arange(0.0, 360.0, 2.0)
    png = skyplot_png(az, np.full(az.shape, 20.0), _tracks(), marker_index=0, title="x", size_px=300)
    with Image.open(io.BytesIO(png)) as im:
        assert im.format == "PNG" and im.size == (300, 30 + 300 + 44)  # title, plot, legend
        # The centre is open sky, the rim inside is the mask colour.
        rgb = im.convert("RGB")
        assert rgb.getpixel((150, 180)) != rgb.getpixel((150, 30 + 40))
