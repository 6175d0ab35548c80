"""The Time tab's charts on a :class:`CellCanvas`: one sample over the forecast window (usable
satellites stacked by constellation, PDOP, fix shading) and one segment (share of it with a fix).

Both share one time axis: plot column ``c`` shows epochs ``edges[c]:edges[c+1]`` at their worst
(the fewest satellites, the smallest share, no fix if any epoch has none), so a short outage is
never averaged away at a narrow terminal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from geoloc_studio.app.canvas import CellCanvas
from geoloc_studio.app.palette import DARK, Palette

if TYPE_CHECKING:  # the forecast package loads with the first forecast, not at start-up
    from geoloc_studio.forecast.timeofday import SampleSeries, SegmentSeries

LEFT_COLS = 5  # left axis labels
RIGHT_COLS = 5  # PDOP axis labels (the segment chart keeps the same width so the time axes line up)
_STEPS_MIN = (15, 30, 60, 120, 180, 360, 720, 1440)


@dataclass
class SampleChart:
    series: SampleSeries
    epoch: int  # the time marker (the Sky tab's epoch)


@dataclass
class SegmentChart:
    series: SegmentSeries
    epoch: int
    label: str  # the segment's id


def plot_width(width: int) -> int:
    return max(width - LEFT_COLS - RIGHT_COLS, 2)


def column_edges(n_epochs: int, plot_w: int) -> np.ndarray:
    """(plot_w + 1,) epoch edges of the plot columns (each column holds at least one epoch)."""
    return np.linspace(0, n_epochs, plot_w + 1).astype(np.int64)


def epoch_at(x_cell: int, width: int, n_epochs: int) -> int:
    """The epoch under cell column ``x_cell`` (a click), clamped to the window."""
    frac = (x_cell - LEFT_COLS + 0.5) / plot_width(width)
    return int(np.clip(np.round(frac * n_epochs - 0.5), 0, n_epochs - 1))


def column_of(epoch: float, n_epochs: int, plot_w: int) -> int:
    return LEFT_COLS + int(np.clip(np.floor((epoch + 0.5) / max(n_epochs, 1) * plot_w), 0, plot_w - 1))


def _time_axis(canvas: CellCanvas, row: int, times_utc: np.ndarray, p: Palette) -> None:
    """``HH:MM`` labels at round times (the date at midnight), as many as fit apart."""
    n = times_utc.size
    plot_w = plot_width(canvas.width)
    if n < 2:
        return
    step_s = float((times_utc[1] - times_utc[0]) / np.timedelta64(1, "s")) or 1.0
    cols_per_min = plot_w / (n * step_s / 60.0)
    step_min = next((s for s in _STEPS_MIN if s * cols_per_min >= 9), _STEPS_MIN[-1])
    t0 = times_utc[0].astype("datetime64[m]")
    first = (t0 + np.timedelta64(-int(t0.astype(np.int64)) % step_min, "m"))
    free_from = 0
    t = first
    while t <= times_utc[-1]:
        frac_epoch = float((t - times_utc[0]) / np.timedelta64(1, "s")) / step_s
        col = column_of(frac_epoch - 0.5, n, plot_w)
        text = str(t)[11:16]
        if text == "00:00":
            text = str(t)[5:10]
        c = min(max(col - 2, 4), canvas.width - len(text))
        if c >= free_from:
            canvas.text(row, c, text, p.text, p.background)
            free_from = c + len(text) + 1
        t = t + np.timedelta64(step_min, "m")
    canvas.text(row, 0, "UTC", p.muted, p.background)


def _marker(canvas: CellCanvas, epoch: int, n_epochs: int, rows: int, p: Palette) -> None:
    col = column_of(epoch, n_epochs, plot_width(canvas.width))
    ink = canvas.ink(p.cursor)
    canvas.vline(col * 2 + 1, 4, rows * 4 - 1, ink, dash=1)
    canvas.text(0, col, "▼", p.cursor, None)


def draw_sample_chart(canvas: CellCanvas, chart: SampleChart, p: Palette = DARK) -> None:
    """Usable satellites at one sample, stacked by constellation, with PDOP on the right axis.

    The sky behind the stack takes the palette's GNSS shade where the sample has a fix and its
    visual shade where it has none; the dashed threshold line is ``min_satellites``, the dashed
    text-coloured one ``max_pdop``.
    """
    s = chart.series
    w, h = canvas.width, canvas.height
    canvas.fill[:] = p.background
    n = s.times_utc.size
    if n == 0:
        return
    rows = max(h - 1, 1)  # the bottom row is the time axis
    px_h, plot_w = 2 * rows, plot_width(w)
    edges = column_edges(n, plot_w)
    total = s.total.astype(np.int64)
    ymax = float(max(int(total.max()) if total.size else 0, s.min_satellites + 2))
    ymax = float(np.ceil(ymax / 5.0) * 5.0)
    # Each column shows its worst epoch (the first with the fewest usable); no fix if any epoch of it has none.
    starts = np.minimum(edges[:-1], n - 1)
    worst = np.minimum.reduceat(total * n + np.arange(n), starts) % n
    col_fix = np.minimum.reduceat(s.fix.astype(np.int8), starts).astype(bool)
    cum = np.cumsum(s.usable[:, worst].astype(np.int64), axis=0)  # (c, plot_w)
    tops = np.clip(px_h - np.round(cum / ymax * px_h).astype(np.int64), 0, px_h)
    # Pixel row y of a column is in the first band whose top is at or above it, else it is sky.
    inside = np.arange(px_h)[None, :, None] >= tops[:, None, :]  # (c, px_h, plot_w)
    band = np.argmax(inside, axis=0)
    bands = np.array([p.constellation(c) for c in s.constellations] or [p.gnss_shade], dtype=np.uint8)
    sky = np.where(col_fix[None, :, None], np.array(p.gnss_shade, np.uint8), np.array(p.visual_shade, np.uint8))
    canvas.fill[:px_h, LEFT_COLS:LEFT_COLS + plot_w] = np.where(inside.any(axis=0)[..., None], bands[band], sky)
    dots_h = rows * 4

    def ydot(v, vmax):
        return dots_h - 1 - np.asarray(v, dtype=np.float64) / vmax * (dots_h - 1)

    x0, x1 = LEFT_COLS * 2, (LEFT_COLS + plot_w) * 2 - 1
    canvas.hline(float(ydot(s.min_satellites, ymax)), x0, x1, canvas.ink(p.threshold), dash=2)
    pmax = max(2.0 * s.max_pdop, 4.0)
    pdop_ink = canvas.ink(p.text)
    canvas.hline(float(ydot(s.max_pdop, pmax)), x0, x1, pdop_ink, dash=1)
    pdop = np.where(np.isfinite(s.pdop), np.minimum(s.pdop, pmax), np.nan)
    xs = LEFT_COLS * 2 + (np.arange(n) + 0.5) / n * (plot_w * 2)
    canvas.polyline(xs, ydot(pdop, pmax), pdop_ink)
    _marker(canvas, chart.epoch, n, rows, p)
    for v in sorted({0, s.min_satellites, int(ymax)}):
        canvas.text(int(ydot(v, ymax) // 4), 0, f"{v:>3d}", p.threshold if v == s.min_satellites else p.text,
                    p.background)
    right = LEFT_COLS + plot_w + 1
    for v in sorted({0.0, s.max_pdop, pmax}):
        canvas.text(int(ydot(v, pmax) // 4), right, f"{v:g}"[:4], p.text, p.background)
    _time_axis(canvas, h - 1, s.times_utc, p)


def draw_segment_chart(canvas: CellCanvas, chart: SegmentChart, p: Palette = DARK) -> None:
    """The share of the segment with a fix per column and its best window.

    The share is filled in the green of the Sky tab's time bar (the palette's selected GNSS
    shade), the rest in the visual shade behind the sample chart's no-fix columns.
    """
    s = chart.series
    w, h = canvas.width, canvas.height
    canvas.fill[:] = p.background
    n = s.times_utc.size
    if n == 0:
        return
    rows = max(h - 1, 1)
    px_h, plot_w = 2 * rows, plot_width(w)
    edges = column_edges(n, plot_w)
    share = np.minimum.reduceat(s.share_fix, np.minimum(edges[:-1], n - 1))
    tops = np.clip(px_h - np.round(share * px_h).astype(np.int64), 0, px_h)
    filled = np.arange(px_h)[:, None] >= tops[None, :]  # (px_h, plot_w)
    canvas.fill[:px_h, LEFT_COLS:LEFT_COLS + plot_w] = np.where(
        filled[..., None], np.array(p.gnss_shade_sel, np.uint8), np.array(p.visual_shade, np.uint8))
    first, stop = s.best_window()
    if stop > first:
        c0, c1 = column_of(first, n, plot_w), column_of(stop - 1, n, plot_w)
        bar = "├" + "─" * max(c1 - c0 - 1, 0) + "┤" if c1 > c0 else "┃"
        canvas.text(0, c0, bar, p.cursor, None)
        label = " best "
        at = c0 + (c1 - c0 + 1 - len(label)) // 2 if c1 - c0 + 1 >= len(label) + 2 else c1 + 1
        if at + len(label) > LEFT_COLS + plot_w:
            at = c0 - len(label)
        canvas.text(0, at, label, p.cursor, p.background)
    _marker(canvas, chart.epoch, n, rows, p)
    dots_h = rows * 4
    for v, text in ((0.0, "  0%"), (0.5, " 50%"), (1.0, "100%")):
        canvas.text(int((dots_h - 1 - v * (dots_h - 1)) // 4), 0, text, p.text, p.background)
    _time_axis(canvas, h - 1, s.times_utc, p)
