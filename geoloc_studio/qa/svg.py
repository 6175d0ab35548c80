"""Small inline SVG plots along chainage for the HTML report (no plotting library, no network)."""

from __future__ import annotations

import math
from html import escape

import numpy as np

GOOD, BAD, NONE, VISUAL, INK, GRID = "#2e9d4c", "#d23c3c", "#c9ccd1", "#f3d9d9", "#222", "#e3e5e8"
UNKNOWN = "#e0a526"  # the forecast could not tell (partial DSM)
FONT = 'font-family="system-ui, sans-serif" font-size="11"'


def nice_step(span: float, target: int = 8) -> float:
    raw = span / max(target, 1)
    mag = 10 ** math.floor(math.log10(raw)) if raw > 0 else 1.0
    return next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)


class Axis:
    """Chainage (m) to pixels over [x0_m, x1_m] in a plot area ``left``..``width - right``."""

    def __init__(self, x0_m: float, x1_m: float, width: int = 900, left: int = 70, right: int = 16):
        self.x0, self.x1 = float(x0_m), float(x1_m) if x1_m > x0_m else float(x0_m) + 1.0
        self.width, self.left, self.right = width, left, right

    def px(self, x_m) -> np.ndarray | float:
        return self.left + (np.asarray(x_m, float) - self.x0) / (self.x1 - self.x0) * (self.width - self.left - self.right)

    def ticks(self, top: float, bottom: float) -> str:
        step = nice_step(self.x1 - self.x0)
        out = []
        for t in np.arange(math.ceil(self.x0 / step) * step, self.x1 + 1e-9, step):
            x = self.px(t)
            out.append(f'<line x1="{x:.1f}" y1="{top}" x2="{x:.1f}" y2="{bottom}" stroke="{GRID}"/>'
                       f'<text x="{x:.1f}" y="{bottom + 13}" text-anchor="middle" {FONT}>{t:g}</text>')
        out.append(f'<text x="{self.width - self.right}" y="{bottom + 26}" text-anchor="end" {FONT}>chainage (m)</text>')
        return "".join(out)


def _svg(width: int, height: int, body: str, title: str) -> str:
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" '
            f'role="img" aria-label="{escape(title)}"><title>{escape(title)}</title>{body}</svg>')


def _band(ax: Axis, start_m: float, end_m: float, y: float, h: float, fill: str, extra: str = "") -> str:
    x0, x1 = ax.px(max(start_m, ax.x0)), ax.px(min(end_m, ax.x1))
    if x1 <= x0:
        x1 = x0 + 1
    return f'<rect x="{x0:.1f}" y="{y}" width="{x1 - x0:.1f}" height="{h}" fill="{fill}"{extra}/>'


def _label(x: float, y: float, text: str, anchor: str = "end", weight: str = "normal") -> str:
    return f'<text x="{x}" y="{y}" text-anchor="{anchor}" font-weight="{weight}" {FONT}>{escape(text)}</text>'


def coverage_strip(start_m: float, end_m: float, window: tuple[float, float], keyframe_ch: np.ndarray, gaps,
                   radius_m: float, title: str) -> str:
    """The segment with its covered and uncovered stretches and a tick per keyframe."""
    ax = Axis(*window)
    body = [ax.ticks(8, 64), _band(ax, start_m, end_m, 8, 56, VISUAL)]
    body.append(_band(ax, start_m, end_m, 30, 16, GOOD))
    for g in gaps:
        body.append(_band(ax, g.start_m, g.end_m, 30, 16, BAD))
    for c in np.asarray(keyframe_ch, float):
        if ax.x0 <= c <= ax.x1:
            x = ax.px(c)
            body.append(f'<line x1="{x:.1f}" y1="12" x2="{x:.1f}" y2="26" stroke="{INK}" stroke-width="0.6"/>')
    body += [_label(ax.left - 6, 23, "keyframes"), _label(ax.left - 6, 42, f"≤ {radius_m:g} m")]
    return _svg(ax.width, 100, "".join(body), title)


def density_bars(edges_m: np.ndarray, counts: np.ndarray, start_m: float, end_m: float, title: str) -> str:
    ax = Axis(float(edges_m[0]), float(edges_m[-1]))
    top, bottom = 10, 110
    peak = max(int(np.max(counts)) if len(counts) else 0, 1)
    body = [_band(ax, start_m, end_m, top, bottom - top, VISUAL), ax.ticks(top, bottom)]
    ystep = nice_step(peak, 4)
    for v in np.arange(0, peak + 1e-9, ystep):
        y = bottom - v / peak * (bottom - top)
        body.append(f'<line x1="{ax.left}" y1="{y:.1f}" x2="{ax.width - ax.right}" y2="{y:.1f}" stroke="{GRID}"/>'
                    + _label(ax.left - 6, y + 4, f"{v:g}"))
    for a, b, n in zip(edges_m[:-1], edges_m[1:], counts):
        h = n / peak * (bottom - top)
        x0, x1 = ax.px(a), ax.px(b)
        body.append(f'<rect x="{x0 + 1:.1f}" y="{bottom - h:.1f}" width="{max(x1 - x0 - 2, 1):.1f}" height="{h:.1f}" '
                    f'fill="#4a78b5"><title>{a:g}-{b:g} m: {int(n)} points</title></rect>')
    body.append(_label(12, top + 8, "points", "start"))
    return _svg(ax.width, bottom + 32, "".join(body), title)


def relocalisation_plot(chainage_m: np.ndarray, success: np.ndarray, error_m: np.ndarray, start_m: float,
                        end_m: float, window: tuple[float, float], title: str) -> str:
    """Relocalised frames (dots, at their error when one is measured) and lost frames (crosses)."""
    ax = Axis(*window)
    ch = np.asarray(chainage_m, float)
    err = np.asarray(error_m, float)
    has_err = np.isfinite(err) & success
    top, bottom = 10, 130
    lost_y = bottom - 8
    body = [_band(ax, start_m, end_m, top, bottom - top, VISUAL), ax.ticks(top, bottom)]
    if has_err.any():
        peak = max(float(np.percentile(err[has_err], 99)) * 1.1, 0.05)
        ystep = nice_step(peak, 4)
        plot_bottom = lost_y - 12
        for v in np.arange(0, peak + 1e-9, ystep):
            y = plot_bottom - v / peak * (plot_bottom - top)
            body.append(f'<line x1="{ax.left}" y1="{y:.1f}" x2="{ax.width - ax.right}" y2="{y:.1f}" stroke="{GRID}"/>'
                        + _label(ax.left - 6, y + 4, f"{v:g}"))
        body.append(_label(12, top + 8, "error (m)", "start"))

        def y_of(e):
            return plot_bottom - min(e, peak) / peak * (plot_bottom - top)
    else:
        body.append(_label(ax.left - 6, (top + lost_y) / 2 + 4, "relocalised"))

        def y_of(e):
            return (top + lost_y) / 2
    for c, ok, e in zip(ch, success, err):
        if not np.isfinite(c):
            continue
        x = ax.px(c)
        if ok:
            y = y_of(e) if np.isfinite(e) else (top + lost_y) / 2
            body.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="2.4" fill="{GOOD}"/>')
        else:
            body.append(f'<path d="M{x - 3:.1f},{lost_y - 3} l6,6 m0,-6 l-6,6" stroke="{BAD}" stroke-width="1.6"/>')
    body.append(_label(ax.left - 6, lost_y + 4, "lost"))
    return _svg(ax.width, bottom + 32, "".join(body), title)


def _runs_of(chainage_m: np.ndarray, value: np.ndarray, spacing_m: float) -> list[tuple[float, float, bool]]:
    """(start, end, value) of runs of equal ``value`` over consecutive samples (a hole splits a run)."""
    c = np.asarray(chainage_m, float)
    v = np.asarray(value, bool)
    out: list[tuple[float, float, bool]] = []
    for k in range(len(c)):
        lo, hi = c[k] - spacing_m / 2, c[k] + spacing_m / 2
        if out and out[-1][2] == v[k] and abs(out[-1][1] - lo) < 1e-6:
            out[-1] = (out[-1][0], hi, bool(v[k]))
        else:
            out.append((lo, hi, bool(v[k])))
    return out


def forecast_strip(route_length_m: float, chainage_m: np.ndarray, forecast_denied: np.ndarray, drive_bad: np.ndarray,
                   stretches, spacing_m: float, title: str, forecast_unknown: np.ndarray | None = None) -> str:
    """Two rows along the whole route: the forecast at the drive's time and the drive's fixes;
    grey where the drive did not pass, amber where the forecast is unknown (partial DSM). The
    visual segments are shaded behind, named above."""
    ax = Axis(0.0, route_length_m)
    body = [ax.ticks(16, 82)]
    for st in stretches:
        if st.mode == "visual":
            body.append(_band(ax, st.start_m, st.end_m, 16, 66, VISUAL)
                        + _label(float(ax.px((st.start_m + st.end_m) / 2)), 12, st.id, "middle"))
    for y, values in ((24, forecast_denied), (54, drive_bad)):
        body.append(_band(ax, 0, route_length_m, y, 22, NONE))
        for lo, hi, bad in _runs_of(chainage_m, values, spacing_m):
            body.append(_band(ax, max(lo, 0.0), min(hi, route_length_m), y, 22, BAD if bad else GOOD))
    if forecast_unknown is not None:
        for lo, hi, unknown in _runs_of(chainage_m, forecast_unknown, spacing_m):
            if unknown:
                body.append(_band(ax, max(lo, 0.0), min(hi, route_length_m), 24, 22, UNKNOWN))
    body += [_label(ax.left - 6, 39, "forecast"), _label(ax.left - 6, 69, "drive")]
    return _svg(ax.width, 114, "".join(body), title)


def legend(items: list[tuple[str, str]]) -> str:
    parts, x = [], 4
    for colour, text in items:
        parts.append(f'<rect x="{x}" y="3" width="12" height="12" fill="{colour}"/>'
                     f'<text x="{x + 16}" y="13" {FONT}>{escape(text)}</text>')
        x += 24 + 6.5 * len(text)
    return _svg(int(x) + 4, 18, "".join(parts), "legend")
