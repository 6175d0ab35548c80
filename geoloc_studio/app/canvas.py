"""A terminal-cell raster with square pixels: half-block fills under braille lines.

A terminal cell is about twice as tall as it is wide. Drawing in two layers keeps shapes true:

- the *fill* layer has 1 x 2 pixels per cell (upper and lower half block), so each pixel is square;
- the *dot* layer has 2 x 4 braille dots per cell, also square, twice as fine as the fill.

A cell with any dot shows a braille glyph coloured by its highest-priority dot over the mean of its
two fill pixels; a cell without dots shows ``▀`` with the upper pixel as foreground and the lower as
background. Text written with :meth:`CellCanvas.text` replaces the cell.
"""

from __future__ import annotations

import numpy as np
from rich.color import Color
from rich.segment import Segment
from rich.style import Style

RGB = tuple[int, int, int]

# Bit of braille dot (row, column) inside a cell, per the Unicode braille block.
_BRAILLE_BITS = np.array([[0x01, 0x08], [0x02, 0x10], [0x04, 0x20], [0x40, 0x80]], dtype=np.uint16)


class CellCanvas:
    """A ``width`` x ``height`` cell raster; dot coordinates run 0..2*width, 0..4*height (y down)."""

    def __init__(self, width: int, height: int, background: RGB = (0, 0, 0)):
        self.width = max(int(width), 1)
        self.height = max(int(height), 1)
        self.fill = np.empty((2 * self.height, self.width, 3), dtype=np.uint8)
        self.fill[:] = background
        self.dots = np.zeros((4 * self.height, 2 * self.width), dtype=np.uint8)
        self._palette: list[RGB] = [(0, 0, 0)]
        self._text: dict[tuple[int, int], tuple[str, RGB, RGB | None]] = {}

    # -- colours -----------------------------------------------------------------------------
    def ink(self, rgb: RGB) -> int:
        """Register a dot colour; inks registered later win when dots share a cell."""
        self._palette.append(tuple(int(c) for c in rgb))
        return len(self._palette) - 1

    # -- dot layer ---------------------------------------------------------------------------
    def points(self, x: np.ndarray, y: np.ndarray, ink: int | np.ndarray) -> None:
        """Set the dots nearest to dot coordinates ``x``, ``y`` (clipped to the canvas)."""
        xi = np.floor(np.asarray(x, dtype=np.float64)).astype(np.int64)
        yi = np.floor(np.asarray(y, dtype=np.float64)).astype(np.int64)
        inks = np.broadcast_to(np.asarray(ink, dtype=np.uint8), xi.shape)
        ok = (xi >= 0) & (xi < self.dots.shape[1]) & (yi >= 0) & (yi < self.dots.shape[0])
        xi, yi, inks = xi[ok], yi[ok], inks[ok]
        # Higher inks must win where points overlap: write in ascending ink order.
        order = np.argsort(inks, kind="stable")
        cur = self.dots[yi[order], xi[order]]
        self.dots[yi[order], xi[order]] = np.maximum(cur, inks[order])

    def polyline(self, x: np.ndarray, y: np.ndarray, ink: int | np.ndarray, dash: int = 0) -> None:
        """Draw segments between consecutive vertices; ``ink`` per vertex colours the segment after it.

        ``dash`` > 0 leaves gaps: only every other run of ``dash`` dots is drawn. NaN vertices
        break the line.
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if x.size < 2:
            if x.size == 1 and np.isfinite(x[0]) and np.isfinite(y[0]):
                self.points(x, y, ink if np.isscalar(ink) else np.asarray(ink)[:1])
            return
        inks = np.broadcast_to(np.asarray(ink, dtype=np.uint8), x.shape)[:-1]
        x0, y0, x1, y1 = x[:-1], y[:-1], x[1:], y[1:]
        ok = np.isfinite(x0) & np.isfinite(y0) & np.isfinite(x1) & np.isfinite(y1)
        x0, y0, x1, y1, inks = x0[ok], y0[ok], x1[ok], y1[ok], inks[ok]
        # Skip segments entirely off-canvas so a zoomed-in map costs only what is visible.
        w, h = self.dots.shape[1], self.dots.shape[0]
        vis = ~(((x0 < 0) & (x1 < 0)) | ((x0 >= w) & (x1 >= w)) | ((y0 < 0) & (y1 < 0)) | ((y0 >= h) & (y1 >= h)))
        x0, y0, x1, y1, inks = x0[vis], y0[vis], x1[vis], y1[vis], inks[vis]
        if x0.size == 0:
            return
        steps = np.ceil(np.maximum(np.abs(x1 - x0), np.abs(y1 - y0)) * 2).astype(np.int64) + 1
        steps = np.minimum(steps, 4 * (w + h))
        seg = np.repeat(np.arange(x0.size), steps)
        start = np.cumsum(steps) - steps
        t = (np.arange(seg.size) - start[seg]) / np.maximum(steps[seg] - 1, 1)
        px = x0[seg] + (x1 - x0)[seg] * t
        py = y0[seg] + (y1 - y0)[seg] * t
        if dash > 0:
            along = np.cumsum(np.hypot(np.diff(px, prepend=px[0]), np.diff(py, prepend=py[0])))
            keep = (np.floor(along / dash).astype(np.int64) % 2) == 0
            px, py, seg = px[keep], py[keep], seg[keep]
        self.points(px, py, inks[seg])

    def hline(self, y: float, x0: float, x1: float, ink: int, dash: int = 0) -> None:
        self.polyline(np.array([x0, x1]), np.array([y, y]), ink, dash=dash)

    def vline(self, x: float, y0: float, y1: float, ink: int, dash: int = 0) -> None:
        self.polyline(np.array([x, x]), np.array([y0, y1]), ink, dash=dash)

    def circle(self, cx: float, cy: float, r: float, ink: int, dash: int = 0) -> None:
        n = max(int(2 * np.pi * r * 2), 16)
        a = np.linspace(0.0, 2 * np.pi, n + 1)
        self.polyline(cx + r * np.sin(a), cy - r * np.cos(a), ink, dash=dash)

    # -- text layer --------------------------------------------------------------------------
    def text(self, row: int, col: int, s: str, fg: RGB, bg: RGB | None = None) -> None:
        """Write ``s`` from cell (row, col); characters off the canvas are dropped."""
        if not 0 <= row < self.height:
            return
        for i, ch in enumerate(s):
            c = col + i
            if 0 <= c < self.width:
                self._text[(row, c)] = (ch, fg, bg)

    # -- output ------------------------------------------------------------------------------
    def lines(self) -> list[list[Segment]]:
        """The canvas as one list of rich segments per cell row (runs of equal style merged).

        Vectorised per cell; Python work is per run of equal style, not per cell.
        """
        h, w = self.height, self.width
        cells = self.dots.reshape(h, 4, w, 2)
        codes = ((cells > 0) * _BRAILLE_BITS[None, :, None, :]).sum(axis=(1, 3))
        fg_idx = cells.max(axis=(1, 3))
        top = self.fill[0::2]
        bottom = self.fill[1::2]
        mean = ((top.astype(np.uint16) + bottom) // 2).astype(np.uint8)
        palette = np.array(self._palette, dtype=np.uint8)
        dotted = (codes > 0)[..., None]
        fg = np.where(dotted, palette[fg_idx], top)
        bg = np.where(dotted, mean, bottom)
        flat = (top == bottom).all(axis=-1)
        chars = np.where(codes > 0, 0x2800 + codes, np.where(flat, 0x20, 0x2580)).astype(np.uint32)
        for (r, c), (ch, tfg, tbg) in self._text.items():
            chars[r, c] = ord(ch)
            fg[r, c] = tfg
            bg[r, c] = tbg if tbg is not None else mean[r, c]
        # A blank cell shows only its background: give it a matching foreground so runs merge.
        blank = chars == 0x20
        fg[blank] = bg[blank]
        f32, b32 = fg.astype(np.int64), bg.astype(np.int64)
        key = (f32[..., 0] << 40) | (f32[..., 1] << 32) | (f32[..., 2] << 24) | (b32[..., 0] << 16) | (b32[..., 1] << 8) | b32[..., 2]
        styles: dict[int, Style] = {}
        out: list[list[Segment]] = []
        for r in range(h):
            text = chars[r].astype("<u4").tobytes().decode("utf-32-le")
            krow = key[r]
            cuts = (np.flatnonzero(krow[1:] != krow[:-1]) + 1).tolist()
            segs: list[Segment] = []
            for a, b in zip([0, *cuts], [*cuts, w]):
                k = int(krow[a])
                st = styles.get(k)
                if st is None:
                    st = Style(color=Color.from_rgb(*fg[r, a].tolist()), bgcolor=Color.from_rgb(*bg[r, a].tolist()))
                    styles[k] = st
                segs.append(Segment(text[a:b], st))
            out.append(segs)
        return out

    def plain(self) -> str:
        """The canvas as plain text (glyphs only), for tests and logs."""
        return "\n".join("".join(s.text for s in row) for row in self.lines())


def nice_length(target: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above ``target`` (for scale bars and axis ticks)."""
    if not np.isfinite(target) or target <= 0:
        return 1.0
    k = np.floor(np.log10(target))
    for m in (5.0, 2.0, 1.0):
        if m * 10**k <= target:
            return float(m * 10**k)
    return float(10**k)
