"""Horizon masks from a DSM: the highest obstruction per sample and true azimuth.

Scheme (see docs/forecast.md): each DSM cell is a solid block with a flat top, and every ray
visits *every* cell it crosses (exact grid traversal, Amanatides-Woo), scoring the cell at the
distance where its top rises highest, after the Earth-curvature drop ``d**2 / (2 R)``
(geometric, no refraction): the entry distance for a top above the antenna. The result is the
exact horizon of that block surface, so it is never below a nearest-cell march at any step.
Blocks of 8 x 8 cells whose max height cannot beat a ray's best angle so far are jumped over.
The kernel is compiled with numba (``geoloc_studio.terrain._traverse``), imported on first use.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
from pyproj import CRS, Proj, Transformer

from geoloc_studio.progress import Progress, check_cancel
from geoloc_studio.terrain.dsm import DsmWindow

EARTH_RADIUS_M = 6371000.0
BLOCK_SHIFTS = (3, 6)  # the traversal jumps over max-pooled blocks of 8 and 64 cells


@dataclass
class HorizonMasks:
    """Horizon of ``n`` points at ``a`` true azimuths."""

    azimuths_deg: np.ndarray  # (a,) clockwise from true north
    horizon_deg: np.ndarray  # (n, a) nan where the ray starts outside the DSM
    covered_m: np.ndarray  # (n, a) distance along the ray with DSM data
    convergence_deg: np.ndarray  # (n,) grid convergence used
    max_distance_m: float


def curvature_drop_m(distance_m):
    """How far the Earth's surface falls below the local horizontal plane at ``distance_m``."""
    return np.asarray(distance_m) ** 2 / (2.0 * EARTH_RADIUS_M)


def grid_convergence_deg(crs, x_m, y_m) -> np.ndarray:
    """Meridian convergence at projected points: the true azimuth of grid north, degrees.

    A direction with true azimuth ``alpha`` has grid bearing ``alpha - convergence``.
    """
    crs = CRS.from_user_input(crs)
    to_geo = Transformer.from_crs(crs, crs.geodetic_crs, always_xy=True)
    lon, lat = to_geo.transform(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
    return np.asarray(Proj(crs).get_factors(lon, lat).meridian_convergence, dtype=np.float64)


def sky_view_factor(horizon_deg: np.ndarray) -> np.ndarray:
    """Cosine-weighted sky-view factor of a horizontal surface: mean of cos^2(horizon) over azimuth.

    1 for an open plane, 0.5 for a horizon of 45 deg all round; nan horizons count as open
    (callers flag those samples as unknown). Negative horizons count as 0.
    """
    h = np.radians(np.clip(np.nan_to_num(horizon_deg, nan=0.0), 0.0, 90.0))
    return np.mean(np.cos(h) ** 2, axis=-1)


def block_max(z_m: np.ndarray, factor: int) -> np.ndarray:
    """Max of ``z_m`` per ``factor`` x ``factor`` block (float64); +inf where a block holds nan or runs off the grid.

    +inf makes such blocks impossible to jump over, so the traversal finds the first nodata
    cell and the grid edge exactly. Applied to its own output it builds the next level.
    """
    nr, nc = z_m.shape
    br, bc = nr // factor, nc // factor
    # max propagates nan, which is what a block with nodata must become (then +inf).
    rows = z_m[:br * factor].reshape(br, factor, nc).max(axis=1)
    inner = np.maximum.reduce([rows[:, k:bc * factor:factor] for k in range(factor)]).astype(np.float64)
    out = np.full((-(-nr // factor), -(-nc // factor)), np.inf)
    out[:br, :bc] = np.where(np.isnan(inner), np.inf, inner)
    return out


def horizon_masks(
    dsm: DsmWindow,
    x_m,
    y_m,
    antenna_z_m,
    azimuth_step_deg: float = 2.0,
    max_distance_m: float = 500.0,
    convergence_deg=None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    chunk_rays: int = 16384,
    needed_above_deg: float | None = None,
) -> HorizonMasks:
    """Horizon elevation (degrees) at every point for true azimuths ``0, step, ..., 360 - step``.

    ``antenna_z_m`` is the absolute antenna height in the DSM's vertical datum. Rays are
    traced to ``max_distance_m`` or until the DSM has no data (``covered_m``); a ray with no
    data at all has a nan horizon. ``convergence_deg`` defaults to the DSM CRS's meridian
    convergence at each point, turning true azimuths into grid bearings. The first call in a
    fresh environment compiles the numba kernel (cached on disk afterwards).

    ``needed_above_deg`` (>= 0, e.g. the elevation cut-off) says which horizons a caller uses:
    a ray with nothing above the eye then gets 0 deg instead of its exact negative horizon
    (a walk over every cell to ``max_distance_m``), unless an adjacent azimuth rises above
    ``needed_above_deg``, where a mask interpolated between the two could reach it. Masks,
    sky-view factor (negative counts as 0) and unknown rays are unchanged for such a caller.
    """
    from geoloc_studio.terrain import _traverse

    x = np.atleast_1d(np.asarray(x_m, dtype=np.float64))
    y = np.atleast_1d(np.asarray(y_m, dtype=np.float64))
    z0 = np.broadcast_to(np.asarray(antenna_z_m, dtype=np.float64), x.shape)
    if not 0 < azimuth_step_deg <= 90:
        raise ValueError("azimuth_step_deg must be in (0, 90]")
    azimuths = np.arange(0.0, 360.0 - 1e-9, azimuth_step_deg)
    if convergence_deg is None:
        convergence_deg = grid_convergence_deg(dsm.crs, x, y)
    conv = np.broadcast_to(np.asarray(convergence_deg, dtype=np.float64), x.shape)
    z = np.ascontiguousarray(dsm.z_m, dtype=np.float32)
    bmax1 = block_max(z, 1 << BLOCK_SHIFTS[0])
    bmax2 = block_max(bmax1, 1 << (BLOCK_SHIFTS[1] - BLOCK_SHIFTS[0]))
    finite = np.isfinite(bmax1)
    top_m = float(bmax1.max()) if finite.all() else (float(np.nanmax(z)) if np.isfinite(z).any() else -np.inf)

    bearing = np.radians(azimuths[None, :] - conv[:, None])  # grid bearings (n, a)
    row0, col0 = dsm.pixel(x, y)
    n, a = x.size, azimuths.size
    rows = np.repeat(np.asarray(row0, dtype=np.float64), a)
    cols = np.repeat(np.asarray(col0, dtype=np.float64), a)
    drow = (np.cos(bearing) / dsm.transform.e).ravel()
    dcol = (np.sin(bearing) / dsm.transform.a).ravel()
    zr = np.repeat(z0, a)
    tan_best = np.empty(n * a)
    covered = np.empty(n * a)
    per_chunk = max(a, (chunk_rays // a) * a)
    negatives = needed_above_deg is None
    if not negatives and needed_above_deg < 0:
        raise ValueError("needed_above_deg must be >= 0 (a negative horizon counts then)")
    for start in range(0, n * a, per_chunk):
        check_cancel(cancel, "horizon computation")
        sl = slice(start, min(start + per_chunk, n * a))
        _traverse.trace_rays(z, bmax1, BLOCK_SHIFTS[0], bmax2, BLOCK_SHIFTS[1], top_m, rows[sl], cols[sl], drow[sl],
                             dcol[sl], zr[sl], float(max_distance_m), 1.0 / (2.0 * EARTH_RADIUS_M), tan_best[sl],
                             covered[sl], negatives)
        if progress is not None:
            progress(sl.stop / (n * a), f"horizon masks: {sl.stop // a}/{n} samples")
    if not negatives and n:
        tan_ray = tan_best.reshape(n, a)
        high = tan_ray > np.tan(np.radians(needed_above_deg))
        again = np.flatnonzero(((tan_ray == 0.0) & (np.roll(high, 1, axis=1) | np.roll(high, -1, axis=1))).ravel())
        if again.size:
            check_cancel(cancel, "horizon computation")
            best2, covered2 = np.empty(again.size), np.empty(again.size)
            _traverse.trace_rays(z, bmax1, BLOCK_SHIFTS[0], bmax2, BLOCK_SHIFTS[1], top_m, rows[again], cols[again],
                                 drow[again], dcol[again], zr[again], float(max_distance_m),
                                 1.0 / (2.0 * EARTH_RADIUS_M), best2, covered2, True)
            tan_best[again], covered[again] = best2, covered2
    ok = np.isfinite(zr)
    horizon = np.degrees(np.arctan(tan_best))
    horizon[(covered <= 0) | ~ok] = np.nan
    return HorizonMasks(
        azimuths_deg=azimuths,
        horizon_deg=horizon.reshape(n, a),
        covered_m=np.where(ok, covered, 0.0).reshape(n, a),
        convergence_deg=np.array(conv),
        max_distance_m=float(max_distance_m),
    )


def unknown_rays(masks: HorizonMasks, antenna_z_m, top_m: float, elevation_cutoff_deg: float = 0.0) -> np.ndarray:
    """(n, a) rays whose uncovered far part could hide an obstruction that matters.

    Beyond ``covered_m`` nothing is known; assuming nothing there is higher than ``top_m``
    (the highest surface in the DSM window), an obstruction there reaches at most
    ``atan((top_m - z0) / covered_m)``. A ray is unknown when that could exceed both its
    traced horizon and the cut-off; rays with no data at all are always unknown.
    """
    z0 = np.asarray(antenna_z_m, dtype=np.float64)[:, None]
    cov = masks.covered_m
    short = cov < masks.max_distance_m - 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        hidden = np.degrees(np.arctan2(top_m - z0 - curvature_drop_m(cov), cov))
    traced = np.nan_to_num(masks.horizon_deg, nan=-90.0)
    return (short & (hidden > np.maximum(traced, elevation_cutoff_deg))) | np.isnan(masks.horizon_deg)
