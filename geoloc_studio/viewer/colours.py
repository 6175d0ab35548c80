"""Colours of the viewer: colour maps for points, route modes, QA poses and satellite rays (uint8 RGB)."""

from __future__ import annotations

import numpy as np

from geoloc_studio.forecast.segments import MODE_GNSS, MODE_UNKNOWN, MODE_VISUAL

#: Route mode colours, the product's convention: green = RTK-GNSS, red = visual localisation.
MODE_RGB = {MODE_GNSS: (34, 197, 94), MODE_VISUAL: (239, 68, 68), MODE_UNKNOWN: (148, 163, 184)}
USABLE_RGB = (34, 197, 94)
BLOCKED_RGB = (239, 68, 68)
MASK_RGB = (250, 204, 21)
FAILED_RGB = (217, 70, 239)
KEYFRAME_RGB = (56, 189, 248)
# darker than they look: viser's lights wash the mesh out
GROUND_RGB = (110, 118, 110)
BUILDING_RGB = (176, 140, 104)

COLOUR_BY = ("rgb", "tile", "observations", "height")

# Stops of a perceptually ordered map (viridis-like): low = dark blue, high = yellow.
_STOPS = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], np.float64)


def colour_map(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(n, 3) uint8 colours of ``values`` scaled from ``lo`` (dark) to ``hi`` (bright); NaN is grey."""
    v = np.asarray(values, np.float64)
    span = hi - lo if hi > lo else 1.0
    t = np.clip((v - lo) / span, 0.0, 1.0) * (len(_STOPS) - 1)
    i = np.minimum(np.floor(np.nan_to_num(t)).astype(np.int64), len(_STOPS) - 2)
    f = (np.nan_to_num(t) - i)[:, None]
    out = _STOPS[i] * (1 - f) + _STOPS[i + 1] * f
    out[~np.isfinite(v)] = 128
    return out.astype(np.uint8)


def error_colours(error_m: np.ndarray, good_m: float = 0.1, bad_m: float = 1.0) -> np.ndarray:
    """Green at or below ``good_m``, through yellow, to red at ``bad_m`` and beyond; NaN (no reference) is green."""
    e = np.asarray(error_m, np.float64)
    t = np.clip((np.log10(np.maximum(e, 1e-6)) - np.log10(good_m)) / (np.log10(bad_m) - np.log10(good_m)), 0, 1)
    t[~np.isfinite(e)] = 0.0
    green, yellow, red = np.array(USABLE_RGB, float), np.array([250, 204, 21.0]), np.array(BLOCKED_RGB, float)
    lo = t[:, None] < 0.5
    a = np.where(lo, green + (yellow - green) * (2 * t[:, None]), yellow + (red - yellow) * (2 * t[:, None] - 1))
    return a.astype(np.uint8)


def tile_colour(index: int) -> tuple[int, int, int]:
    """A distinct colour per tile index (golden-ratio hue steps)."""
    import colorsys

    r, g, b = colorsys.hsv_to_rgb((index * 0.618033988749895) % 1.0, 0.65, 0.95)
    return int(r * 255), int(g * 255), int(b * 255)
