"""The time-of-day picture (one sample and one segment over the forecast window) as SVG or PNG.

Top panel: usable satellites at the sample stacked by constellation, PDOP on the right axis, the
``min_satellites`` and ``max_pdop`` lines, the background green where the sample has a fix and red
where it has none. Bottom panel: the share of the segment's length with a fix, its best window
marked. Both on one UTC time axis. The layout is drawn once into a list of shapes which either
backend writes, so the SVG and the PNG are the same picture. Pillow is imported in :func:`timeplot_png`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from xml.sax.saxutils import escape

import numpy as np

from geoloc_studio.forecast.skyplot import CONSTELLATION_COLOURS, OTHER_COLOUR
from geoloc_studio.forecast.timeofday import SampleSeries, SegmentSeries, window_text

FIX_COLOUR = "#dcfce7"
NO_FIX_COLOUR = "#fecaca"
SHARE_COLOUR = "#16a34a"
MIN_SAT_COLOUR = "#d97706"
PDOP_COLOUR = "#111827"
MARKER_COLOUR = "#2563eb"
NAMES = {"gps": "GPS", "galileo": "Galileo", "glonass": "GLONASS", "beidou": "BeiDou", "qzss": "QZSS"}
_TICK_HOURS = (1, 2, 3, 6, 12, 24)


@dataclass
class _Figure:
    width: int
    height: int
    shapes: list[tuple] = field(default_factory=list)

    def rect(self, x, y, w, h, fill):
        self.shapes.append(("rect", float(x), float(y), float(w), float(h), fill))

    def line(self, x1, y1, x2, y2, stroke, width=1.0, dash=0):
        self.shapes.append(("line", float(x1), float(y1), float(x2), float(y2), stroke, width, dash))

    def polyline(self, xs, ys, stroke, width=1.5):
        """Breaks where a y is nan."""
        xs, ys = np.asarray(xs, float), np.asarray(ys, float)
        ok = np.isfinite(ys)
        m = np.concatenate([[False], ok, [False]]).astype(np.int8)
        d = np.diff(m)
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            if b - a >= 2:
                self.shapes.append(("poly", list(zip(xs[a:b].tolist(), ys[a:b].tolist())), stroke, width))

    def text(self, x, y, s, size=11, fill="#111827", anchor="start", bold=False):
        self.shapes.append(("text", float(x), float(y), str(s), size, fill, anchor, bold))


def _colour(c: str) -> str:
    return CONSTELLATION_COLOURS.get(c, OTHER_COLOUR)


def _time_axis(fig: _Figure, times_utc: np.ndarray, x_of, y: float) -> None:
    n = times_utc.size
    span_h = float((times_utc[-1] - times_utc[0]) / np.timedelta64(1, "h")) if n > 1 else 1.0
    step_h = next((h for h in _TICK_HOURS if span_h / h <= 12), 24)
    t0 = times_utc[0].astype("datetime64[h]")
    t = t0 + np.timedelta64(-int(t0.astype(np.int64)) % step_h, "h")
    if t < times_utc[0]:
        t += np.timedelta64(step_h, "h")
    while t <= times_utc[-1]:
        x = x_of(t)
        fig.line(x, y, x, y + 4, "#374151")
        s = str(t)
        fig.text(x, y + 16, s[5:10] if s[11:13] == "00" else f"{s[11:13]}:00", 10, "#374151", "middle")
        t += np.timedelta64(step_h, "h")


def _layout(sample: SampleSeries, segment: SegmentSeries | None, title: str, segment_label: str,
            marker_index: int | None, width_px: int) -> _Figure:
    times = sample.times_utc
    n = times.size
    left, right = 56.0, 56.0
    plot_w = width_px - left - right
    head = 54.0
    top_h, bottom_h, gap = 200.0, 90.0, 64.0
    height = head + top_h + (gap + bottom_h if segment is not None else 0) + 68
    fig = _Figure(width_px, int(height))
    fig.rect(0, 0, width_px, height, "#ffffff")
    fig.text(width_px / 2, 20, title, 15, anchor="middle", bold=True)
    t_first, t_last = (str(times[i].astype("datetime64[m]")).replace("T", " ") for i in (0, n - 1))
    step_s = float((times[1] - times[0]) / np.timedelta64(1, "s")) if n > 1 else 0.0
    fig.text(width_px / 2, 38, f"forecast window {t_first} to {t_last} UTC, every {step_s:g} s", 11, "#374151", "middle")
    edge_w = plot_w / max(n, 1)

    def x_epoch(i):
        return left + np.asarray(i, float) * edge_w

    def x_time(t):
        return left + float((t - times[0]) / np.timedelta64(1, "s")) / max(step_s, 1.0) * edge_w + edge_w / 2

    # -- top panel: the sample -------------------------------------------------------------
    y0 = head
    total = sample.total
    ymax = float(np.ceil(max(int(total.max()) if total.size else 0, sample.min_satellites + 2) / 5.0) * 5.0)
    pmax = max(2.0 * sample.max_pdop, 4.0)

    def y_sat(v):
        return y0 + top_h - np.asarray(v, float) / ymax * top_h

    def y_pdop(v):
        return y0 + top_h - np.asarray(v, float) / pmax * top_h

    for a, b, ok in _runs_of(sample.fix):
        fig.rect(x_epoch(a), y0, (b - a) * edge_w, top_h, FIX_COLOUR if ok else NO_FIX_COLOUR)
    cum = np.cumsum(sample.usable, axis=0)
    for k, c in enumerate(sample.constellations):
        lo = cum[k - 1] if k else np.zeros(n)
        for i in range(n):
            if cum[k, i] > lo[i]:
                fig.rect(x_epoch(i), y_sat(cum[k, i]), edge_w, (cum[k, i] - lo[i]) / ymax * top_h, _colour(c))
    fig.line(left, y_sat(sample.min_satellites), left + plot_w, y_sat(sample.min_satellites), MIN_SAT_COLOUR, 2, 6)
    fig.line(left, y_pdop(sample.max_pdop), left + plot_w, y_pdop(sample.max_pdop), PDOP_COLOUR, 1.2, 3)
    p = np.where(np.isfinite(sample.pdop), np.minimum(sample.pdop, pmax), np.nan)
    fig.polyline(x_epoch(np.arange(n) + 0.5), y_pdop(p), PDOP_COLOUR, 1.6)
    fig.line(left, y0, left, y0 + top_h, "#374151")
    fig.line(left + plot_w, y0, left + plot_w, y0 + top_h, "#374151")
    fig.line(left, y0 + top_h, left + plot_w, y0 + top_h, "#374151")
    for v in sorted({0, sample.min_satellites, int(ymax // 2), int(ymax)}):
        fig.text(left - 6, float(y_sat(v)) + 4, v, 10, MIN_SAT_COLOUR if v == sample.min_satellites else "#374151", "end")
    for v in sorted({0.0, sample.max_pdop, pmax}):
        fig.text(left + plot_w + 6, float(y_pdop(v)) + 4, f"{v:g}", 10, "#374151")
    fig.text(left + plot_w + 6, y0 - 4, "PDOP", 10, "#374151")
    fig.text(left, y0 - 4, f"at {sample.chainage_m:.0f} m: usable satellites by constellation (stacked) and PDOP; "
                           f"a fix at {sample.fix_share:.0%} of the epochs", 11, "#111827")
    _time_axis(fig, times, x_time, y0 + top_h)
    marker = None
    if marker_index is not None and 0 <= marker_index < n:
        marker = float(x_epoch(marker_index + 0.5))
        fig.line(marker, y0, marker, y0 + top_h, MARKER_COLOUR, 1.2, 2)
    # -- bottom panel: the segment ------------------------------------------------------------
    y1 = y0 + top_h + gap
    if segment is not None:
        fig.rect(left, y1, plot_w, bottom_h, NO_FIX_COLOUR)
        for i in range(n):
            h = float(segment.share_fix[i]) * bottom_h
            if h > 0:
                fig.rect(x_epoch(i), y1 + bottom_h - h, edge_w, h, SHARE_COLOUR)
        fig.line(left, y1 + bottom_h, left + plot_w, y1 + bottom_h, "#374151")
        fig.line(left, y1, left, y1 + bottom_h, "#374151")
        for v in (0.0, 0.5, 1.0):
            fig.text(left - 6, y1 + bottom_h - v * bottom_h + 4, f"{v:.0%}", 10, "#374151", "end")
        first, stop = segment.best_window()
        share = float(segment.share_fix[first]) if stop > first else 0.0
        fig.text(left, y1 - 18, f"{segment_label}: share of its length with a fix", 11, "#111827")
        if stop > first and share > 0:
            xa, xb = float(x_epoch(first)), float(x_epoch(stop))
            fig.line(xa, y1 - 6, xb, y1 - 6, MARKER_COLOUR, 2)
            fig.line(xa, y1 - 10, xa, y1 - 2, MARKER_COLOUR, 2)
            fig.line(xb, y1 - 10, xb, y1 - 2, MARKER_COLOUR, 2)
            what = "all of it" if share >= 1 - 1e-9 else f"{share:.0%} of it"
            fig.text(left + plot_w, y1 - 18, f"best: {window_text(times, first, stop)}, {what}", 11,
                     MARKER_COLOUR, "end", True)
        else:
            fig.text(left + plot_w, y1 - 18, "no fix in it at any time", 11, "#b91c1c", "end", True)
        _time_axis(fig, times, x_time, y1 + bottom_h)
        if marker is not None:
            fig.line(marker, y1, marker, y1 + bottom_h, MARKER_COLOUR, 1.2, 2)
        y_leg = y1 + bottom_h + 34
    else:
        y_leg = y1 - gap + 34
    # -- legend ----------------------------------------------------------------------------------
    x = left
    items: list[tuple[str, str]] = [(_colour(c), NAMES.get(c, c)) for c in sample.constellations]
    items += [(FIX_COLOUR, "fix"), (NO_FIX_COLOUR, "no fix")]
    if segment is not None:
        items.append((SHARE_COLOUR, "segment with a fix"))
    for col, label in items:
        fig.rect(x, y_leg - 10, 12, 12, col)
        fig.text(x + 16, y_leg, label, 11)
        x += 30 + 6.2 * len(label)
    x, y_leg = left, y_leg + 20
    for col, dash, label in ((PDOP_COLOUR, 0, "PDOP"), (MIN_SAT_COLOUR, 6, f"min {sample.min_satellites} satellites"),
                             (PDOP_COLOUR, 3, f"max PDOP {sample.max_pdop:g}")):
        fig.line(x, y_leg - 4, x + 22, y_leg - 4, col, 2 if dash != 3 else 1.2, dash)
        fig.text(x + 26, y_leg, label, 11)
        x += 40 + 6.2 * len(label)
    if marker is not None:
        t = str(times[marker_index].astype("datetime64[m]"))[11:16]
        fig.line(x, y_leg - 10, x, y_leg + 2, MARKER_COLOUR, 1.2, 2)
        fig.text(x + 6, y_leg, f"{t} UTC (the app's time marker)", 11)
    return fig


def _runs_of(mask: np.ndarray) -> list[tuple[int, int, bool]]:
    m = np.asarray(mask, dtype=bool)
    if not m.size:
        return []
    cuts = np.flatnonzero(m[1:] != m[:-1]) + 1
    starts, stops = np.r_[0, cuts], np.r_[cuts, m.size]
    return [(int(a), int(b), bool(m[a])) for a, b in zip(starts, stops)]


def timeplot_svg(sample: SampleSeries, segment: SegmentSeries | None = None, *, title: str = "",
                 segment_label: str = "", marker_index: int | None = None, width_px: int = 960) -> str:
    """The picture as a standalone SVG document."""
    fig = _layout(sample, segment, title, segment_label, marker_index, width_px)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{fig.width}" height="{fig.height}" '
           f'viewBox="0 0 {fig.width} {fig.height}" font-family="DejaVu Sans, Arial, sans-serif">']
    anchors = {"start": "start", "middle": "middle", "end": "end"}
    for shape in fig.shapes:
        kind = shape[0]
        if kind == "rect":
            _, x, y, w, h, fill = shape
            out.append(f'<rect x="{x:.2f}" y="{y:.2f}" width="{w + 0.05:.2f}" height="{h:.2f}" fill="{fill}"/>')
        elif kind == "line":
            _, x1, y1, x2, y2, stroke, width, dash = shape
            d = f' stroke-dasharray="{dash},{dash}"' if dash else ""
            out.append(f'<line x1="{x1:.2f}" y1="{y1:.2f}" x2="{x2:.2f}" y2="{y2:.2f}" stroke="{stroke}" '
                       f'stroke-width="{width}"{d}/>')
        elif kind == "poly":
            _, pts, stroke, width = shape
            p = " ".join(f"{a:.2f},{b:.2f}" for a, b in pts)
            out.append(f'<polyline points="{p}" fill="none" stroke="{stroke}" stroke-width="{width}"/>')
        else:
            _, x, y, s, size, fill, anchor, bold = shape
            b = ' font-weight="bold"' if bold else ""
            out.append(f'<text x="{x:.2f}" y="{y:.2f}" font-size="{size}" fill="{fill}" '
                       f'text-anchor="{anchors[anchor]}"{b}>{escape(s)}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def timeplot_png(sample: SampleSeries, segment: SegmentSeries | None = None, *, title: str = "",
                 segment_label: str = "", marker_index: int | None = None, width_px: int = 960) -> bytes:
    """The same picture as PNG bytes (drawn at 2x and downsampled for smooth edges)."""
    import io

    from PIL import Image, ImageDraw, ImageFont

    fig = _layout(sample, segment, title, segment_label, marker_index, width_px)
    k = 2
    img = Image.new("RGB", (fig.width * k, fig.height * k), "white")
    d = ImageDraw.Draw(img)
    fonts: dict[tuple[int, bool], object] = {}
    anchors = {"start": "ls", "middle": "ms", "end": "rs"}
    for shape in fig.shapes:
        kind = shape[0]
        if kind == "rect":
            _, x, y, w, h, fill = shape
            d.rectangle([x * k, y * k, (x + w) * k, (y + h) * k], fill=fill)
        elif kind == "line":
            _, x1, y1, x2, y2, stroke, width, dash = shape
            wpx = max(int(round(width * k)), 1)
            if not dash:
                d.line([x1 * k, y1 * k, x2 * k, y2 * k], fill=stroke, width=wpx)
                continue
            length = float(np.hypot(x2 - x1, y2 - y1))
            for s0 in np.arange(0.0, length, 2 * dash):
                s1 = min(s0 + dash, length)
                a, b = s0 / length, s1 / length
                d.line([(x1 + (x2 - x1) * a) * k, (y1 + (y2 - y1) * a) * k,
                        (x1 + (x2 - x1) * b) * k, (y1 + (y2 - y1) * b) * k], fill=stroke, width=wpx)
        elif kind == "poly":
            _, pts, stroke, width = shape
            d.line([(a * k, b * k) for a, b in pts], fill=stroke, width=max(int(round(width * k)), 1), joint="curve")
        else:
            _, x, y, s, size, fill, anchor, bold = shape
            font = fonts.get((size, bold))
            if font is None:
                font = fonts[(size, bold)] = ImageFont.load_default(size=(size + (1 if bold else 0)) * k)
            d.text((x * k, y * k), s, fill=fill, font=font, anchor=anchors[anchor])
    img = img.resize((fig.width, fig.height), Image.LANCZOS)
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True)
    return buf.getvalue()
