"""The sky plot ("donut") as SVG text or PNG bytes, for reports and the app's export.

Polar projection: the rim is elevation 0 deg, the centre 90 deg, north up, east right (as seen
looking up from below with a map on the ground: the usual GNSS sky plot). The horizon mask (the
sky hidden by buildings and terrain) is filled; azimuths the DSM does not cover (NaN horizon) are
drawn as *unknown*, never as open sky. Satellite tracks are solid where the satellite is usable
and dashed where it is blocked or below the cut-off.

This module only draws: callers pass plain arrays. Pillow is imported inside :func:`skyplot_png`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from xml.sax.saxutils import escape

import numpy as np

#: Display colour per constellation (shared by the app so pictures and screen agree).
CONSTELLATION_COLOURS: dict[str, str] = {
    "gps": "#3b82f6",
    "galileo": "#a855f7",
    "glonass": "#f97316",
    "beidou": "#14b8a6",
    "qzss": "#eab308",
}
OTHER_COLOUR = "#6b7280"
SKY_COLOUR = "#e8f1fb"
MASK_COLOUR = "#8b7766"
UNKNOWN_COLOUR = "#c7c7c7"
BLOCKED_COLOUR = "#9ca3af"


@dataclass(frozen=True)
class SkyTrack:
    """One satellite over the time window: az/el per epoch (NaN when not computed)."""

    name: str
    constellation: str
    az_deg: np.ndarray
    el_deg: np.ndarray
    usable: np.ndarray
    detail: str = ""  # the marker's tooltip in SVG (e.g. "R07 = COSMOS 2477 (745)"); the name when empty


def polar_xy(az_deg: np.ndarray, el_deg: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Offsets from the plot centre (x right, y *down*) for azimuth/elevation on a plot of ``radius``."""
    az = np.radians(np.asarray(az_deg, dtype=np.float64))
    r = radius * (90.0 - np.clip(np.asarray(el_deg, dtype=np.float64), 0.0, 90.0)) / 90.0
    return r * np.sin(az), -r * np.cos(az)


def _colour(constellation: str) -> str:
    return CONSTELLATION_COLOURS.get(constellation.lower(), OTHER_COLOUR)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index runs where ``mask`` is true."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _track_runs(track) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """Pieces of a track above the horizontal plane, split where usability changes.

    Neighbouring pieces share their boundary epoch so the drawn track has no gaps.
    """
    el = np.asarray(track.el_deg, dtype=np.float64)
    az = np.asarray(track.az_deg, dtype=np.float64)
    usable = np.asarray(track.usable, dtype=bool)
    up = np.isfinite(el) & np.isfinite(az) & (el >= 0.0)
    pieces = []
    for a, b in _runs(up):
        for flag in (True, False):
            for s, e in _runs(usable[a:b] == flag):
                s, e = a + s, a + e
                e2 = min(e + 1, b)
                pieces.append((az[s:e2], el[s:e2], flag))
    return pieces


def _horizon_polygon(az_deg: np.ndarray, horizon_deg: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The visible-sky outline: horizon elevation per azimuth, unknown bins drawn at 90 deg.

    The visible sky is star-shaped around the zenith, so this closed outline is a simple polygon.
    """
    h = np.where(np.isfinite(horizon_deg), np.maximum(horizon_deg, 0.0), 90.0)
    order = np.argsort(az_deg)
    return polar_xy(np.asarray(az_deg)[order], h[order], radius)


def _unknown_wedges(az_deg: np.ndarray, horizon_deg: np.ndarray) -> list[tuple[float, float]]:
    """Azimuth intervals (deg, start < end) without DSM coverage, adjacent bins merged."""
    az = np.asarray(az_deg, dtype=np.float64)
    if az.size == 0:
        return []
    order = np.argsort(az)
    az = az[order]
    unknown = ~np.isfinite(np.asarray(horizon_deg, dtype=np.float64)[order])
    step = 360.0 / az.size
    return [(az[a] - step / 2, az[b - 1] + step / 2) for a, b in _runs(unknown)]


def skyplot_svg(
    horizon_az_deg: np.ndarray,
    horizon_deg: np.ndarray,
    tracks: Iterable = (),
    *,
    marker_index: int | None = None,
    cutoff_deg: float | None = None,
    title: str = "",
    subtitle: str = "",
    size_px: int = 480,
) -> str:
    """The sky plot as a standalone SVG document.

    ``tracks`` are :class:`SkyTrack` (or objects with the same attributes);
    ``marker_index`` marks each satellite at that epoch with its name.
    """
    tracks = list(tracks)
    pad = 34
    head = 44 if (title or subtitle) else 0
    legend_h = 40
    r = size_px / 2 - pad
    cx, cy = size_px / 2, head + size_px / 2
    height = head + size_px + legend_h
    out: list[str] = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{size_px}" height="{height}" '
        f'viewBox="0 0 {size_px} {height}" font-family="DejaVu Sans, Arial, sans-serif">',
        f'<rect width="{size_px}" height="{height}" fill="#ffffff"/>',
    ]
    if title:
        out.append(f'<text x="{size_px / 2:.1f}" y="20" text-anchor="middle" font-size="15" font-weight="bold">{escape(title)}</text>')
    if subtitle:
        out.append(f'<text x="{size_px / 2:.1f}" y="37" text-anchor="middle" font-size="11" fill="#374151">{escape(subtitle)}</text>')
    # Mask first, then the visible sky on top of it: what remains coloured is the obstruction.
    out.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="{r:.1f}" fill="{MASK_COLOUR}"/>')
    hx, hy = _horizon_polygon(np.asarray(horizon_az_deg), np.asarray(horizon_deg, dtype=np.float64), r)
    pts = " ".join(f"{cx + x:.1f},{cy + y:.1f}" for x, y in zip(hx, hy))
    out.append(f'<polygon points="{pts}" fill="{SKY_COLOUR}"/>')
    for a0, a1 in _unknown_wedges(np.asarray(horizon_az_deg), np.asarray(horizon_deg, dtype=np.float64)):
        if a1 - a0 >= 359.9:
            out.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="{r:.1f}" fill="{UNKNOWN_COLOUR}"/>')
            continue
        wx, wy = polar_xy(np.array([a0, a0, a1]), np.array([90.0, 0.0, 0.0]), r)
        large = 1 if a1 - a0 > 180 else 0
        out.append(
            f'<path d="M{cx + wx[0]:.1f},{cy + wy[0]:.1f} L{cx + wx[1]:.1f},{cy + wy[1]:.1f} '
            f'A{r:.1f},{r:.1f} 0 {large} 1 {cx + wx[2]:.1f},{cy + wy[2]:.1f} Z" fill="{UNKNOWN_COLOUR}"/>'
        )
    for el in (30, 60):
        rr = r * (90 - el) / 90
        out.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="{rr:.1f}" fill="none" stroke="#6b7280" '
                   'stroke-width="0.7" stroke-dasharray="3,3"/>')
        out.append(f'<text x="{cx + 3:.1f}" y="{cy - rr - 2:.1f}" font-size="10" fill="#4b5563">{el}°</text>')
    if cutoff_deg is not None and cutoff_deg > 0:
        rr = r * (90 - cutoff_deg) / 90
        out.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="{rr:.1f}" fill="none" stroke="#dc2626" '
                   'stroke-width="0.8" stroke-dasharray="1,3"/>')
    out.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="{r:.1f}" fill="none" stroke="#111827" stroke-width="1.2"/>')
    out.append(f'<line x1="{cx - r:.1f}" y1="{cy:.1f}" x2="{cx + r:.1f}" y2="{cy:.1f}" stroke="#6b7280" stroke-width="0.5"/>')
    out.append(f'<line x1="{cx:.1f}" y1="{cy - r:.1f}" x2="{cx:.1f}" y2="{cy + r:.1f}" stroke="#6b7280" stroke-width="0.5"/>')
    for label, az in (("N", 0), ("E", 90), ("S", 180), ("W", 270)):
        lx, ly = polar_xy(np.array([az]), np.array([0.0]), r + 14)
        out.append(f'<text x="{cx + lx[0]:.1f}" y="{cy + ly[0] + 5:.1f}" text-anchor="middle" font-size="13" '
                   f'font-weight="bold">{label}</text>')
    for tr in tracks:
        col = _colour(tr.constellation)
        for az, el, ok in _track_runs(tr):
            x, y = polar_xy(az, el, r)
            pts = " ".join(f"{cx + a:.1f},{cy + b:.1f}" for a, b in zip(x, y))
            if ok:
                out.append(f'<polyline points="{pts}" fill="none" stroke="{col}" stroke-width="2"/>')
            else:
                out.append(f'<polyline points="{pts}" fill="none" stroke="{BLOCKED_COLOUR}" stroke-width="1.2" stroke-dasharray="3,3"/>')
    if marker_index is not None:
        for tr in tracks:
            el = np.asarray(tr.el_deg, dtype=np.float64)
            if not (0 <= marker_index < el.size) or not np.isfinite(el[marker_index]) or el[marker_index] < 0:
                continue
            x, y = polar_xy(np.asarray(tr.az_deg)[marker_index : marker_index + 1], el[marker_index : marker_index + 1], r)
            ok = bool(np.asarray(tr.usable)[marker_index])
            fill = _colour(tr.constellation) if ok else "#ffffff"
            stroke = "#111827" if ok else "#dc2626"
            out.append(f'<circle cx="{cx + x[0]:.1f}" cy="{cy + y[0]:.1f}" r="5" fill="{fill}" stroke="{stroke}" '
                       f'stroke-width="1.5"><title>{escape(tr.detail or tr.name)}</title></circle>')
            out.append(f'<text x="{cx + x[0] + 7:.1f}" y="{cy + y[0] + 4:.1f}" font-size="10" fill="#111827">{escape(tr.name)}</text>')
    ly = head + size_px + 8
    items = [("usable", "solid"), ("blocked / below cut-off", "dash")]
    x0 = 12.0
    for label, kind in items:
        dash = ' stroke-dasharray="3,3"' if kind == "dash" else ""
        col = "#111827" if kind == "solid" else BLOCKED_COLOUR
        out.append(f'<line x1="{x0:.1f}" y1="{ly + 6:.1f}" x2="{x0 + 22:.1f}" y2="{ly + 6:.1f}" stroke="{col}" stroke-width="2"{dash}/>')
        out.append(f'<text x="{x0 + 27:.1f}" y="{ly + 10:.1f}" font-size="11">{label}</text>')
        x0 += 40 + 6.5 * len(label)
    out.append(f'<rect x="{x0:.1f}" y="{ly:.1f}" width="12" height="12" fill="{MASK_COLOUR}"/>')
    out.append(f'<text x="{x0 + 16:.1f}" y="{ly + 10:.1f}" font-size="11">horizon mask</text>')
    x0 = 12.0
    for name in sorted({t.constellation.lower() for t in tracks}):
        out.append(f'<rect x="{x0:.1f}" y="{ly + 18:.1f}" width="12" height="12" fill="{_colour(name)}"/>')
        out.append(f'<text x="{x0 + 16:.1f}" y="{ly + 28:.1f}" font-size="11">{escape(name)}</text>')
        x0 += 30 + 6.5 * len(name)
    out.append("</svg>")
    return "\n".join(out) + "\n"


def _hex(col: str) -> tuple[int, int, int]:
    col = col.lstrip("#")
    return int(col[0:2], 16), int(col[2:4], 16), int(col[4:6], 16)


def skyplot_png(
    horizon_az_deg: np.ndarray,
    horizon_deg: np.ndarray,
    tracks: Sequence = (),
    *,
    marker_index: int | None = None,
    cutoff_deg: float | None = None,
    title: str = "",
    subtitle: str = "",
    size_px: int = 480,
) -> bytes:
    """The sky plot as PNG bytes (drawn at 2x and downsampled for smooth edges), with the SVG's
    title, subtitle (the tracks' time span) and legend (line kinds, mask, constellations)."""
    import io

    from PIL import Image, ImageDraw, ImageFont

    k = 2
    tracks = list(tracks)
    head = (30 if title else 0) + (16 if subtitle else 0)
    legend_h = 44
    s = size_px * k
    pad = 34 * k
    r = s / 2 - pad
    cx, cy = s / 2, head * k + s / 2
    img = Image.new("RGB", (s, s + (head + legend_h) * k), "white")
    d = ImageDraw.Draw(img)
    font = ImageFont.load_default(size=12 * k)
    bold = ImageFont.load_default(size=14 * k)
    if title:
        d.text((s / 2, 8 * k), title, fill="black", font=bold, anchor="mt")
    if subtitle:
        d.text((s / 2, (30 if title else 4) * k), subtitle, fill=(55, 65, 81), font=font, anchor="mt")
    d.ellipse([cx - r, cy - r, cx + r, cy + r], fill=_hex(MASK_COLOUR))
    hx, hy = _horizon_polygon(np.asarray(horizon_az_deg), np.asarray(horizon_deg, dtype=np.float64), r)
    d.polygon([(cx + x, cy + y) for x, y in zip(hx, hy)], fill=_hex(SKY_COLOUR))
    for a0, a1 in _unknown_wedges(np.asarray(horizon_az_deg), np.asarray(horizon_deg, dtype=np.float64)):
        arc = np.linspace(a0, a1, 8)
        wx, wy = polar_xy(arc, np.zeros_like(arc), r)
        d.polygon([(cx, cy)] + [(cx + x, cy + y) for x, y in zip(wx, wy)], fill=_hex(UNKNOWN_COLOUR))
    for el in (30, 60):
        rr = r * (90 - el) / 90
        d.ellipse([cx - rr, cy - rr, cx + rr, cy + rr], outline=(107, 114, 128), width=k)
        d.text((cx + 3 * k, cy - rr - 2 * k), f"{el}°", fill=(75, 85, 99), font=font, anchor="lb")
    if cutoff_deg is not None and cutoff_deg > 0:
        rr = r * (90 - cutoff_deg) / 90
        d.ellipse([cx - rr, cy - rr, cx + rr, cy + rr], outline=(220, 38, 38), width=k)
    d.ellipse([cx - r, cy - r, cx + r, cy + r], outline=(17, 24, 39), width=2 * k)
    d.line([cx - r, cy, cx + r, cy], fill=(107, 114, 128), width=1)
    d.line([cx, cy - r, cx, cy + r], fill=(107, 114, 128), width=1)
    for label, az in (("N", 0), ("E", 90), ("S", 180), ("W", 270)):
        lx, ly = polar_xy(np.array([az]), np.array([0.0]), r + 14 * k)
        d.text((cx + lx[0], cy + ly[0]), label, fill="black", font=bold, anchor="mm")
    for tr in tracks:
        col = _hex(_colour(tr.constellation))
        for az, el, ok in _track_runs(tr):
            x, y = polar_xy(az, el, r)
            pts = [(cx + a, cy + b) for a, b in zip(x, y)]
            if len(pts) < 2:
                continue
            if ok:
                d.line(pts, fill=col, width=2 * k, joint="curve")
            else:
                # Dashes: draw every other short piece of the polyline.
                for i in range(0, len(pts) - 1, 2):
                    d.line(pts[i : i + 2], fill=_hex(BLOCKED_COLOUR), width=k)
    if marker_index is not None:
        for tr in tracks:
            el = np.asarray(tr.el_deg, dtype=np.float64)
            if not (0 <= marker_index < el.size) or not np.isfinite(el[marker_index]) or el[marker_index] < 0:
                continue
            x, y = polar_xy(np.asarray(tr.az_deg)[marker_index : marker_index + 1], el[marker_index : marker_index + 1], r)
            ok = bool(np.asarray(tr.usable)[marker_index])
            px, py = cx + x[0], cy + y[0]
            d.ellipse(
                [px - 5 * k, py - 5 * k, px + 5 * k, py + 5 * k],
                fill=_hex(_colour(tr.constellation)) if ok else (255, 255, 255),
                outline=(17, 24, 39) if ok else (220, 38, 38),
                width=k,
            )
            d.text((px + 7 * k, py), tr.name, fill="black", font=font, anchor="lm")
    _png_legend(d, font, k, (head + size_px + 6) * k, sorted({t.constellation.lower() for t in tracks}))
    img = img.resize((size_px, size_px + head + legend_h), Image.LANCZOS)
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def _png_legend(d, font, k: int, y: float, constellations: list[str]) -> None:
    """The SVG's legend rows on the PNG: line kinds and the mask, then a swatch per constellation."""
    x = 12.0 * k
    d.line([x, y + 6 * k, x + 22 * k, y + 6 * k], fill=(17, 24, 39), width=2 * k)
    d.text((x + 27 * k, y + 6 * k), "usable", fill="black", font=font, anchor="lm")
    x += 90 * k
    for i in range(0, 22, 6):
        d.line([x + i * k, y + 6 * k, x + (i + 3) * k, y + 6 * k], fill=_hex(BLOCKED_COLOUR), width=2 * k)
    d.text((x + 27 * k, y + 6 * k), "blocked / below cut-off", fill="black", font=font, anchor="lm")
    x += 190 * k
    for colour, label in ((MASK_COLOUR, "horizon mask"), (UNKNOWN_COLOUR, "no DSM")):
        d.rectangle([x, y, x + 12 * k, y + 12 * k], fill=_hex(colour))
        d.text((x + 16 * k, y + 6 * k), label, fill="black", font=font, anchor="lm")
        x += (30 + 6.5 * len(label)) * k
    x, y = 12.0 * k, y + 18 * k
    for name in constellations:
        d.rectangle([x, y, x + 12 * k, y + 12 * k], fill=_hex(_colour(name)))
        d.text((x + 16 * k, y + 6 * k), name, fill="black", font=font, anchor="lm")
        x += (30 + 6.5 * len(name)) * k
