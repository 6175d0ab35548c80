"""Pictures drawn onto a :class:`CellCanvas`: the route map, the chainage strip and the sky donut.

Plain functions of numpy arrays so that they can be benchmarked and tested without a terminal.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass, field

import numpy as np

from geoloc_studio.app.canvas import CellCanvas, nice_length
from geoloc_studio.app.loader import Raster
from geoloc_studio.app.palette import DARK, Palette, hex_rgb  # noqa: F401 - hex_rgb is re-exported
from geoloc_studio.forecast.segments import MODE_GNSS, MODE_UNKNOWN, MODE_VISUAL
from geoloc_studio.forecast.skyplot import CONSTELLATION_COLOURS

# The dark palette's colours by their old names (the pictures take a Palette: see app/palette.py).
GREEN = DARK.gnss
RED = DARK.visual
GREY = DARK.muted
YELLOW = DARK.cursor
WHITE = DARK.text
CYAN = DARK.mean
BACKGROUND = DARK.background
NO_DATA = DARK.no_data
SKY = DARK.sky
MASK = DARK.mask
UNKNOWN_SKY = DARK.no_dsm


def mode_colours(p: Palette) -> dict[int, tuple[int, int, int]]:
    return {MODE_UNKNOWN: p.unknown, MODE_GNSS: p.gnss, MODE_VISUAL: p.visual}


MODE_COLOURS = mode_colours(DARK)


def constellation_rgb(name: str, p: Palette = DARK) -> tuple[int, int, int]:
    return p.constellation(name)


# ------------------------------------------------------------------------------------ map
@dataclass
class MapView:
    """What part of the world the map shows: centre and metres per braille dot."""

    centre_x_m: float = 0.0
    centre_y_m: float = 0.0
    m_per_dot: float = 1.0

    def fit(self, xmin: float, ymin: float, xmax: float, ymax: float, width: int, height: int) -> None:
        """Show the box (plus a margin) on a canvas of ``width`` x ``height`` cells, north up."""
        self.centre_x_m = (xmin + xmax) / 2
        self.centre_y_m = (ymin + ymax) / 2
        # A margin keeps the route clear of the scale bar and the north arrow.
        span_x = max(xmax - xmin, 1.0) * 1.08
        span_y = max(ymax - ymin, 1.0) * 1.15
        self.m_per_dot = max(span_x / (2 * width), span_y / (4 * height))

    def to_dots(self, x_m: np.ndarray, y_m: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        dx = (np.asarray(x_m) - self.centre_x_m) / self.m_per_dot + width
        dy = (self.centre_y_m - np.asarray(y_m)) / self.m_per_dot + 2 * height
        return dx, dy


def height_colours(height_above_ground_m: np.ndarray, p: Palette = DARK) -> np.ndarray:
    """RGB for heights above ground: plain open ground, buildings further from it the taller they are."""
    hag = np.asarray(height_above_ground_m, dtype=np.float32)
    out = np.empty((*hag.shape, 3), dtype=np.uint8)
    t = np.clip(np.nan_to_num((hag - 2.0) / 38.0, nan=0.0), 0.0, 1.0)[..., None]
    low = np.array(p.low, dtype=np.float32)
    high = np.array(p.high, dtype=np.float32)
    out[:] = (low + (high - low) * t).astype(np.uint8)
    out[hag < 2.0] = p.ground
    out[~np.isfinite(hag)] = p.no_data
    return out


@dataclass
class RouteLayer:
    x_m: np.ndarray
    y_m: np.ndarray
    chainage_m: np.ndarray
    mode: np.ndarray  # MODE_* per sample
    cursor: int = 0
    labels: list[tuple[float, str, int]] = field(default_factory=list)  # (chainage_m, text, MODE_*)


# Drive track dots by GNSS fix status (-1 none, 0 single, 1 SBAS/float, 2 RTK); the Drives panel uses the same.
# No fix is white (black on light themes): red and green already mean the route's modes.
TRACK_COLOURS = DARK.track


@dataclass
class TrackLayer:
    """A drive's GNSS messages in the working CRS with their fix status."""

    x_m: np.ndarray
    y_m: np.ndarray
    status: np.ndarray


def draw_map(canvas: CellCanvas, view: MapView, raster: Raster | None, route: RouteLayer | None,
             track: TrackLayer | None = None, p: Palette = DARK) -> None:
    """The route over the shaded DSM, north up, with a scale bar, north arrow and chainage ticks.

    ``track`` is drawn as dots coloured by fix status over the route line (the cursor stays on top).
    """
    w, h = canvas.width, canvas.height
    if raster is not None:
        # One fill pixel is 2 x 2 dots; sample the raster at pixel centres (nearest cell).
        px = view.centre_x_m + ((np.arange(w) + 0.5) * 2 - w) * view.m_per_dot
        py = view.centre_y_m - ((np.arange(2 * h) + 0.5) * 2 - 2 * h) * view.m_per_dot
        col = np.floor((px - raster.x0_m) / raster.res_m).astype(np.int64)
        row = np.floor((raster.y0_m - py) / raster.res_m).astype(np.int64)
        rows_ok = (row >= 0) & (row < raster.values.shape[0])
        cols_ok = (col >= 0) & (col < raster.values.shape[1])
        vals = np.full((2 * h, w), np.nan, dtype=np.float32)
        vals[np.ix_(rows_ok, cols_ok)] = raster.values[np.ix_(row[rows_ok], col[cols_ok])]
        canvas.fill[:] = height_colours(vals - raster.ground_m, p)
    else:
        canvas.fill[:] = p.no_data
    modes = mode_colours(p)
    if route is not None and len(route.x_m):
        inks = {m: canvas.ink(c) for m, c in modes.items()}
        dx, dy = view.to_dots(route.x_m, route.y_m, w, h)
        lut = np.zeros(3, dtype=np.uint8)
        for m, ink in inks.items():
            lut[m] = ink
        route_inks = lut[np.asarray(route.mode, dtype=np.int64)]
        # Three parallel passes make the line two dots thick so it reads over the buildings.
        for ox, oy in ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0)):
            canvas.polyline(dx + ox, dy + oy, route_inks)
    if track is not None and len(track.x_m):
        _track_dots(canvas, view, track, p)
    if route is not None and len(route.x_m):
        cursor_ink = canvas.ink(p.cursor)
        i = int(np.clip(route.cursor, 0, len(route.x_m) - 1))
        canvas.circle(dx[i], dy[i], 3.0, cursor_ink)
        canvas.points(np.array([dx[i]]), np.array([dy[i]]), cursor_ink)
        _chainage_ticks(canvas, dx, dy, route.chainage_m, p)
        for chainage_m, text, mode in route.labels:
            i = int(np.argmin(np.abs(route.chainage_m - chainage_m)))
            canvas.text(int(dy[i] // 4) - 1, int(dx[i] // 2) - len(text) // 2, text, (255, 255, 255), modes[mode])
    _scale_bar(canvas, view, p)
    canvas.text(0, w - 3, "▲N", p.text, p.background)


def _track_dots(canvas: CellCanvas, view: MapView, track: TrackLayer, p: Palette) -> None:
    dx, dy = view.to_dots(track.x_m, track.y_m, canvas.width, canvas.height)
    ok = np.isfinite(dx) & np.isfinite(dy)
    # Dots stay apart (every few metres at 10 Hz) so the route shows through; the worse status wins a dot.
    lut = np.zeros(4, dtype=np.uint8)
    for status in (2, 1, 0, -1):
        lut[status + 1] = canvas.ink(p.track[status])
    status = np.clip(np.asarray(track.status, dtype=np.int64), -1, 2)
    canvas.points(dx[ok], dy[ok], lut[status[ok] + 1])


def _chainage_ticks(canvas: CellCanvas, dx: np.ndarray, dy: np.ndarray, chainage_m: np.ndarray, p: Palette) -> None:
    if chainage_m.size < 2:
        return
    # Aim for roughly one label per 12 cells of route drawn on screen.
    drawn_cells = np.hypot(np.diff(dx), np.diff(dy) * 0.5).sum() / 2
    step = nice_length(max(float(chainage_m[-1]) / max(drawn_cells / 12, 1), 1.0))
    for c in np.arange(0.0, float(chainage_m[-1]) + 1e-6, step):
        i = int(np.argmin(np.abs(chainage_m - c)))
        col, row = int(dx[i] // 2) + 1, int(dy[i] // 4)
        canvas.text(row, col, f"{c:.0f}", p.text, None)


def _scale_bar(canvas: CellCanvas, view: MapView, p: Palette) -> None:
    w, h = canvas.width, canvas.height
    target_m = view.m_per_dot * 2 * max(w // 5, 4)
    length_m = nice_length(target_m)
    cells = max(int(round(length_m / (view.m_per_dot * 2))), 1)
    label = f"{length_m:g} m" if length_m < 1000 else f"{length_m / 1000:g} km"
    row = h - 1
    canvas.text(row, 1, "├" + "─" * max(cells - 2, 0) + "┤", p.text, p.background)
    canvas.text(row, 1 + cells + 1, label, p.text, p.background)


# ---------------------------------------------------------------------------------- strip
@dataclass
class StripData:
    chainage_m: np.ndarray
    min_usable: np.ndarray
    mean_usable: np.ndarray
    min_satellites: int
    segments: list[tuple[float, float, str]] = field(default_factory=list)  # (start_m, end_m, mode)
    cursor_m: float = 0.0
    selected: int | None = None  # index into ``segments`` drawn brighter


STRIP_LABEL_COLS = 4


def draw_strip(canvas: CellCanvas, data: StripData, p: Palette = DARK) -> None:
    """Usable satellites along the route: worst epoch (``p.worst``, the visual colour below the
    minimum) and mean (``p.mean``).

    Visual segments are shaded red, GNSS-mode segments green; the dashed ``p.threshold`` line is
    the minimum for a fix; the ``p.cursor`` line is the cursor.
    """
    w, h = canvas.width, canvas.height
    left = STRIP_LABEL_COLS
    plot_w = max(w - left, 2)
    plot_h_dots = (h - 1) * 4  # bottom row holds the chainage labels
    canvas.fill[:] = p.background
    length = float(data.chainage_m[-1]) if data.chainage_m.size else 1.0
    length = max(length, 1e-6)
    ymax = max(float(np.nanmax(data.mean_usable)) if data.mean_usable.size else 0.0, data.min_satellites + 2.0)
    ymax = float(np.ceil(ymax / 2) * 2)

    def xdot(c_m):
        return left * 2 + np.asarray(c_m, dtype=np.float64) / length * (plot_w * 2 - 1)

    def ydot(v):
        return plot_h_dots - 1 - np.asarray(v, dtype=np.float64) / ymax * (plot_h_dots - 1)

    for k, (start_m, end_m, mode) in enumerate(data.segments):
        c0 = int(np.floor(xdot(start_m) / 2))
        c1 = int(np.ceil(xdot(end_m) / 2))
        if k == data.selected:
            colour = p.visual_shade_sel if mode == "visual" else p.gnss_shade_sel
        else:
            colour = p.visual_shade if mode == "visual" else p.gnss_shade
        canvas.fill[: 2 * (h - 1), max(c0, left) : max(c1, c0 + 1)] = colour
    grid = canvas.ink(p.grid)
    for start_m, end_m, _ in data.segments:
        for c_m in (start_m, end_m):
            canvas.vline(float(xdot(c_m)), 0, plot_h_dots - 1, grid, dash=1)
    min_ink = canvas.ink(p.threshold)
    mean_ink = canvas.ink(p.mean)
    worst_ok = canvas.ink(p.worst)
    worst_bad = canvas.ink(p.visual)
    cursor_ink = canvas.ink(p.cursor)
    canvas.hline(ydot(0), left * 2, w * 2 - 1, grid)
    canvas.hline(ydot(data.min_satellites), left * 2, w * 2 - 1, min_ink, dash=2)
    if data.chainage_m.size:
        x = xdot(data.chainage_m)
        canvas.polyline(x, ydot(data.mean_usable), mean_ink)
        worst_inks = np.where(np.asarray(data.min_usable) < data.min_satellites, worst_bad, worst_ok)
        canvas.polyline(x, ydot(data.min_usable), worst_inks.astype(np.uint8))
    canvas.vline(float(xdot(data.cursor_m)), 0, plot_h_dots - 1, cursor_ink)
    for v in (0, data.min_satellites, int(ymax)):
        row = int(ydot(v) // 4)
        canvas.text(row, 0, f"{v:>3d}"[:3], p.threshold if v == data.min_satellites else p.text, p.background)
    step = nice_length(length / max(plot_w / 10, 1))
    free_from = 0
    for c in np.arange(0.0, length + 1e-6, step):
        label = f"{c:.0f}"
        col = min(int(xdot(c) // 2), w - len(label))
        if col >= free_from:  # never let labels run into each other
            canvas.text(h - 1, col, label, p.muted, p.background)
            free_from = col + len(label) + 1
    canvas.text(h - 1, 0, "m ", p.muted, p.background)


# ---------------------------------------------------------------------------------- donut
@dataclass
class DonutData:
    azimuths_deg: np.ndarray  # (a,)
    horizon_deg: np.ndarray  # (a,) nan = not covered by the DSM
    az_deg: np.ndarray | None = None  # (s, e)
    el_deg: np.ndarray | None = None  # (s, e)
    usable: np.ndarray | None = None  # (s, e) bool
    names: list[str] = field(default_factory=list)
    constellations: list[str] = field(default_factory=list)
    epoch: int = 0
    shown: frozenset[str] = frozenset(CONSTELLATION_COLOURS)
    cutoff_deg: float = 0.0
    span: tuple[int, int] | None = None  # epochs [first, last) of the tracks drawn; None = all
    labels: bool = True  # name the satellites at ``epoch``
    slots: tuple[int, ...] = ()  # (s,) GLONASS slot per satellite (0: none), from the satellites domain


_LABEL_RE = re.compile(r"\(([^)]*)\)\s*$")
_PREFIX = {"gps": "G", "galileo": "E", "glonass": "R", "beidou": "C", "qzss": "J"}


def short_label(name: str, constellation: str, slot: int = 0) -> str:
    """A compact satellite label like ``G29`` or ``E11`` from a TLE name such as ``GPS BIIR-2 (PRN 13)``;
    a GLONASS satellite with an orbital ``slot`` is ``R07`` as a receiver shows it, one without keeps
    its vehicle number (``R753``)."""
    if slot:
        from geoloc_studio.satellites.glonass import slot_label  # only once there is a forecast: not at start-up

        return slot_label(slot)
    m = _LABEL_RE.search(str(name))
    token = m.group(1).split()[-1] if m else str(name).split()[-1]
    token = token.split("-")[-1]
    prefix = _PREFIX.get(str(constellation).lower(), "")
    if token.isdigit() or (token[:1].isalpha() and token[1:].isdigit()):
        digits = token.lstrip("ABCDEFGHIJKLMNOPQRSTUVWXYZ")  # a PRN such as 13 or E11
    else:
        # No PRN in the name (a new Galileo "GSAT0223", a GLONASS vehicle "702K"): its own number.
        found = re.findall(r"\d+", token)
        digits = found[-1].lstrip("0")[-3:] if found else token
    return f"{prefix}{digits}"[:4]


def donut_geometry(width: int, height: int) -> tuple[float, float, float]:
    """Centre (dots) and radius (dots) of the largest round donut fitting the canvas with labels."""
    r = min(width * 2 - 12, height * 4 - 12) / 2
    return width, height * 2, max(r, 4.0)


@functools.lru_cache(maxsize=8)
def _donut_pixels(w: int, h: int, n_az: int, az0_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per fill pixel (2 x 2 dots) of a w x h donut: inside the rim, its elevation and its azimuth
    bin (the same for every cursor move: kept, not recomputed per key)."""
    cx, cy, r = donut_geometry(w, h)
    px = (np.arange(w) + 0.5) * 2 - cx
    py = (np.arange(2 * h) + 0.5) * 2 - cy
    gx, gy = np.meshgrid(px, py)
    rr = np.hypot(gx, gy)
    el_pix = 90.0 * (1.0 - np.clip(rr / r, 0.0, 1.0))
    az_pix = np.mod(np.degrees(np.arctan2(gx, -gy)), 360.0)
    bins = np.mod(np.round((az_pix - az0_deg) / (360.0 / max(n_az, 1))).astype(np.int64), max(n_az, 1))
    for a in (rr, el_pix, bins):
        a.setflags(write=False)
    inside = rr <= r
    inside.setflags(write=False)
    return inside, el_pix, bins


def draw_donut(canvas: CellCanvas, data: DonutData, p: Palette = DARK) -> None:
    """Polar sky plot: rim 0 deg, centre 90 deg, north up, east right; horizon mask filled.

    Usable track parts are solid in the constellation colour, blocked ones dashed grey; the
    satellites at ``data.epoch`` are marked (``●`` usable, ``○`` blocked) and labelled.
    """
    w, h = canvas.width, canvas.height
    cx, cy, r = donut_geometry(w, h)
    canvas.fill[:] = p.background
    az = np.asarray(data.azimuths_deg, dtype=np.float64)
    hz = np.asarray(data.horizon_deg, dtype=np.float64)
    inside, el_pix, bins = _donut_pixels(w, h, az.size, float(az[0]) if az.size else 0.0)
    if az.size:
        order = np.argsort(np.mod(az - az[0], 360.0))
        h_pix = hz[order][bins]
    else:
        h_pix = np.zeros_like(el_pix)
    fill = canvas.fill
    fill[inside] = p.sky
    fill[inside & (el_pix < np.nan_to_num(h_pix, nan=-1.0))] = p.mask
    fill[inside & ~np.isfinite(h_pix)] = p.no_dsm
    grid = canvas.ink(p.grid)
    rim = canvas.ink(p.text)
    blocked = canvas.ink(p.unknown)
    for el in (30.0, 60.0):
        canvas.circle(cx, cy, r * (90 - el) / 90, grid, dash=2)
    canvas.hline(cy, cx - r, cx + r, grid, dash=1)
    canvas.vline(cx, cy - r, cy + r, grid, dash=1)
    canvas.circle(cx, cy, r, rim)
    labels: list[tuple[float, float, str, tuple, bool]] = []
    if data.az_deg is not None and data.el_deg is not None and data.usable is not None and data.az_deg.size:
        names = sorted(set(data.constellations))
        const_inks = {name: canvas.ink(p.constellation(name)) for name in names}
        consts = np.asarray(data.constellations)
        shown = np.isin(consts, list(data.shown))
        a = np.radians(np.asarray(data.az_deg, dtype=np.float64))
        e = np.array(data.el_deg, dtype=np.float64)
        if data.span is not None:
            e[:, : max(data.span[0], 0)] = np.nan
            e[:, data.span[1] :] = np.nan
        e[~shown] = np.nan
        rad = r * (90.0 - np.clip(e, 0, 90)) / 90.0
        up = np.nan_to_num(e, nan=-1.0) >= 0
        x = np.where(up, cx + rad * np.sin(a), np.nan)
        y = np.where(up, cy - rad * np.cos(a), np.nan)
        ok = np.asarray(data.usable, dtype=bool)
        # A vertex colours the piece after it, so a piece belongs to a kind when its first vertex does;
        # the kinds share their boundary vertex so tracks have no gaps.
        prev_ok = np.concatenate([ok[:, :1], ok[:, :-1]], axis=1)
        gap = np.full((x.shape[0], 1), np.nan)  # breaks the line between satellites
        keep_ok = ok | prev_ok
        keep_bad = ~ok | ~prev_ok
        xb = np.hstack([np.where(keep_bad, x, np.nan), gap]).ravel()
        yb = np.hstack([np.where(keep_bad, y, np.nan), gap]).ravel()
        canvas.polyline(xb, yb, blocked, dash=1)
        xo = np.hstack([np.where(keep_ok, x, np.nan), gap]).ravel()
        yo = np.hstack([np.where(keep_ok, y, np.nan), gap]).ravel()
        sat_ink = np.array([const_inks[c] for c in consts], dtype=np.uint8)
        inks = np.repeat(sat_ink, x.shape[1] + 1)
        canvas.polyline(xo, yo, inks)
        t = int(np.clip(data.epoch, 0, data.az_deg.shape[1] - 1))
        el_t = np.asarray(data.el_deg, dtype=np.float64)[:, t]
        for k in np.flatnonzero(shown & np.isfinite(el_t) & (el_t >= 0)):
            rr_t = r * (90.0 - min(el_t[k], 90.0)) / 90.0
            labels.append((
                cx + rr_t * np.sin(a[k, t]), cy - rr_t * np.cos(a[k, t]),
                short_label(data.names[k], consts[k], data.slots[k] if data.slots else 0),
                p.constellation(consts[k]), bool(ok[k, t]),
            ))
    for label, az_deg in (("N", 0.0), ("E", 90.0), ("S", 180.0), ("W", 270.0)):
        a = np.radians(az_deg)
        lx = cx + (r + 3) * np.sin(a)
        ly = cy - (r + 4) * np.cos(a)
        canvas.text(int(ly // 4), int(lx // 2), label, p.text, p.background)
    for el in (30, 60):
        rr_el = r * (90 - el) / 90
        canvas.text(int((cy - rr_el) // 4), int(cx // 2) + 1, f"{el}°", p.grid, None)
    cells = [(int(y // 4), int(x // 2)) for x, y, *_ in labels]
    for (row, col), (_, _, _, rgb, ok) in zip(cells, labels):
        canvas.text(row, col, "●" if ok else "○", rgb if ok else p.visual, None)
    if data.labels:
        # Markers first, then each label where it touches nothing written yet (one free cell
        # around it, so two names never run together); a label with no free place is left out.
        taken = {(row, col) for row, col in cells}
        for (row, col), (_, _, text, rgb, ok) in zip(cells, labels):
            n = len(text)
            for r0, c0 in ((row, col + 1), (row, col - n), (row - 1, col - n // 2), (row + 1, col - n // 2),
                           (row - 1, col + 1), (row + 1, col + 1), (row - 1, col - n), (row + 1, col - n)):
                around = {(r0, c) for c in range(c0 - 1, c0 + n + 1)} - {(row, col)}  # its own marker may touch
                if c0 >= 0 and c0 + n <= canvas.width and 0 <= r0 < canvas.height and not around & taken:
                    canvas.text(r0, c0, text, rgb if ok else p.unknown, None)
                    taken |= {(r0, c) for c in range(c0, c0 + n)}
                    break
