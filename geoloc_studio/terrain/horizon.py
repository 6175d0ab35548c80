"""Horizon masks from a DSM: the highest obstruction per sample and true azimuth.

Scheme (see docs/forecast.md): every ray is conceptually marched at ``step_m`` (default a
quarter cell) with nearest-cell heights, and the horizon is the highest elevation angle of
those samples, after the Earth-curvature drop ``d**2 / (2 R)`` (geometric, no refraction).
Instead of visiting every sample, intervals of 2**k samples are bounded from above with a
max-pooled pyramid of the DSM and discarded when their bound cannot beat the best angle found
so far on the ray; survivors are halved. The bound is a true upper bound, so the answer is
*identical* to the dense march, at a cost that grows with the number of rays rather than their
length. All rays of a chunk of samples advance together (no Python loop per ray).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pyproj import CRS, Proj, Transformer

from geoloc_studio.errors import CancelledError
from geoloc_studio.terrain.dsm import DsmWindow

EARTH_RADIUS_M = 6371000.0


@dataclass
class HorizonMasks:
    """Horizon of ``n`` points at ``a`` true azimuths."""

    azimuths_deg: np.ndarray  # (a,) clockwise from true north
    horizon_deg: np.ndarray  # (n, a) nan where the ray starts outside the DSM
    covered_m: np.ndarray  # (n, a) distance along the ray with DSM data
    convergence_deg: np.ndarray  # (n,) grid convergence used
    max_distance_m: float
    step_m: float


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


class _Pyramid:
    """Max heights and any-nodata flags per block of 2**m cells, padded by one block of 'outside'.

    ``Q[m][i + 1, j + 1]`` covers blocks (i..i+1, j..j+1): any axis-aligned square that spans
    at most two blocks per axis is bounded by a single lookup.
    """

    def __init__(self, z_m: np.ndarray, levels: int):
        valid = ~np.isnan(z_m)
        zmax = np.where(valid, z_m, -np.inf).astype(np.float32)
        bad = ~valid
        self.zmax, self.bad = [zmax], [bad]
        self.qmax, self.qbad = [None], [None]
        for _ in range(levels):
            zmax, bad = self._pool(zmax, bad)
            zp = np.pad(zmax, 1, constant_values=-np.inf)
            bp = np.pad(bad, 1, constant_values=True)
            self.zmax.append(zmax)
            self.bad.append(bad)
            self.qmax.append(np.maximum(np.maximum(zp[:-1, :-1], zp[1:, :-1]), np.maximum(zp[:-1, 1:], zp[1:, 1:])))
            self.qbad.append(bp[:-1, :-1] | bp[1:, :-1] | bp[:-1, 1:] | bp[1:, 1:])

    @staticmethod
    def _pool(zmax, bad):
        r, c = zmax.shape
        pr, pc = r % 2, c % 2
        if pr or pc:
            zmax = np.pad(zmax, ((0, pr), (0, pc)), constant_values=-np.inf)
            bad = np.pad(bad, ((0, pr), (0, pc)), constant_values=True)
        z = np.maximum(np.maximum(zmax[0::2, 0::2], zmax[1::2, 0::2]), np.maximum(zmax[0::2, 1::2], zmax[1::2, 1::2]))
        b = bad[0::2, 0::2] | bad[1::2, 0::2] | bad[0::2, 1::2] | bad[1::2, 1::2]
        return z, b

    def square(self, m: int, row, col, half_cells):
        """(max height, any nodata) over the cells meeting the square of ``half_cells`` around (row, col)."""
        block = float(2**m)
        q = self.qmax[m]
        i = np.clip(np.floor((row - half_cells) / block).astype(np.int64) + 1, 0, q.shape[0] - 1)
        j = np.clip(np.floor((col - half_cells) / block).astype(np.int64) + 1, 0, q.shape[1] - 1)
        return q[i, j], self.qbad[m][i, j]


def _cell_values(z_m, row, col):
    r = np.floor(row).astype(np.int64)
    c = np.floor(col).astype(np.int64)
    rows, cols = z_m.shape
    inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    out = np.full(r.shape, np.nan, dtype=np.float32)
    out[inside] = z_m[r[inside], c[inside]]
    return out


def _group_reduce(ray, values, ufunc, target):
    """target[ray] = ufunc(target[ray], values) for items sorted by ray."""
    if ray.size == 0:
        return
    starts = np.flatnonzero(np.r_[True, ray[1:] != ray[:-1]])
    reduced = ufunc.reduceat(values, starts)
    target[ray[starts]] = ufunc(target[ray[starts]], reduced)


def _trace_chunk(dsm: DsmWindow, pyr: _Pyramid, row0, col0, drow, dcol, z0, n_steps: int, step_m: float,
                 top_level: int, level_of: list[int], half_cells: list[float]):
    """Horizon tangent and first invalid sample index for rays given in pixel space."""
    n_rays = row0.shape[0]
    n_top = -(-n_steps // 2**top_level)
    ray = np.repeat(np.arange(n_rays, dtype=np.int64), n_top)
    j0 = np.tile(1 + np.arange(n_top, dtype=np.int64) * 2**top_level, n_rays)

    def pos(r_idx, j):
        d = j * step_m
        return row0[r_idx] + drow[r_idx] * d, col0[r_idx] + dcol[r_idx] * d

    def centre(r_idx, j, k):
        return pos(r_idx, j + (2**k - 1) / 2.0)

    def split(r_idx, j, k, limit):
        half = 2 ** (k - 1)
        r2 = np.repeat(r_idx, 2)
        j2 = np.stack([j, j + half], axis=1).ravel()
        keep = (j2 <= n_steps) & (j2 < limit[r2])
        return r2[keep], j2[keep]

    # Pass 1: first sample without data (nodata or outside), exact thanks to the any-nodata pyramid.
    first_bad = np.full(n_rays, n_steps + 1, dtype=np.int64)
    r_idx, j = ray, j0
    for k in range(top_level, 0, -1):
        rc, cc = centre(r_idx, j, k)
        _, bad = pyr.square(level_of[k], rc, cc, half_cells[k])
        r_idx, j = r_idx[bad], j[bad]
        jm = j + 2 ** (k - 1)
        rm, cm = pos(r_idx, jm)
        is_bad = np.isnan(_cell_values(dsm.z_m, rm, cm)) & (jm <= n_steps)
        _group_reduce(r_idx[is_bad], jm[is_bad], np.minimum, first_bad)
        r_idx, j = split(r_idx, j, k, first_bad)
    rr, cc = pos(r_idx, j)
    is_bad = np.isnan(_cell_values(dsm.z_m, rr, cc))
    _group_reduce(r_idx[is_bad], j[is_bad], np.minimum, first_bad)

    # Pass 2: highest tangent over the valid samples, with branch and bound.
    best = np.full(n_rays, -np.inf)

    def tangent(r_idx, j):
        d = j * step_m
        rr, cc = pos(r_idx, j)
        z = _cell_values(dsm.z_m, rr, cc)
        return (z - z0[r_idx] - curvature_drop_m(d)) / d

    # Seed with exact samples at doubling distances so that pruning bites from the first level.
    seeds = 2 ** np.arange(2, int(np.log2(n_steps)) + 1)
    rs = np.repeat(np.arange(n_rays, dtype=np.int64), seeds.size)
    js = np.tile(seeds, n_rays)
    ok = js < first_bad[rs]
    _group_reduce(rs[ok], tangent(rs[ok], js[ok]), np.maximum, best)

    keep = j0 < first_bad[ray]
    r_idx, j = ray[keep], j0[keep]
    for k in range(top_level, 0, -1):
        rc, cc = centre(r_idx, j, k)
        zmax, _ = pyr.square(level_of[k], rc, cc, half_cells[k])
        d_near = j * step_m
        d_far = np.minimum(j + 2**k - 1, n_steps) * step_m
        num = zmax - z0[r_idx] - curvature_drop_m(d_near)
        bound = np.where(num > 0, num / d_near, num / d_far)
        alive = bound > best[r_idx]
        r_idx, j, bound = r_idx[alive], j[alive], bound[alive]
        jm = j + 2 ** (k - 1)
        ok = (jm <= n_steps) & (jm < first_bad[r_idx])
        _group_reduce(r_idx[ok], tangent(r_idx[ok], jm[ok]), np.maximum, best)
        alive = bound > best[r_idx]
        r_idx, j = split(r_idx[alive], j[alive], k, first_bad)
    _group_reduce(r_idx, tangent(r_idx, j), np.maximum, best)
    return best, first_bad


def horizon_masks(
    dsm: DsmWindow,
    x_m,
    y_m,
    antenna_z_m,
    azimuth_step_deg: float = 2.0,
    max_distance_m: float = 500.0,
    convergence_deg=None,
    step_m: float | None = None,
    progress: Callable[[float, str], None] | None = None,
    cancel: threading.Event | None = None,
    chunk_rays: int = 16384,
) -> HorizonMasks:
    """Horizon elevation (degrees) at every point for true azimuths ``0, step, ..., 360 - step``.

    ``antenna_z_m`` is the absolute antenna height in the DSM's vertical datum. Rays are
    traced to ``max_distance_m`` or until the DSM has no data (``covered_m``); a ray with no
    data at all has a nan horizon. ``convergence_deg`` defaults to the DSM CRS's meridian
    convergence at each point, turning true azimuths into grid bearings.
    """
    x = np.atleast_1d(np.asarray(x_m, dtype=np.float64))
    y = np.atleast_1d(np.asarray(y_m, dtype=np.float64))
    z0 = np.broadcast_to(np.asarray(antenna_z_m, dtype=np.float64), x.shape)
    if not 0 < azimuth_step_deg <= 90:
        raise ValueError("azimuth_step_deg must be in (0, 90]")
    azimuths = np.arange(0.0, 360.0 - 1e-9, azimuth_step_deg)
    if convergence_deg is None:
        convergence_deg = grid_convergence_deg(dsm.crs, x, y)
    conv = np.broadcast_to(np.asarray(convergence_deg, dtype=np.float64), x.shape)
    cw, ch = dsm.cell_m
    step_m = float(step_m or min(cw, ch) / 4.0)
    n_steps = max(1, int(np.floor(max_distance_m / step_m + 1e-9)))
    top_level = max(1, int(np.ceil(np.log2(max(n_steps / 8.0, 2.0)))))
    half_cells = [(2**k - 1) / 2.0 * step_m / min(cw, ch) for k in range(top_level + 1)]
    # Blocks of 2**m cells must hold 2 * half + 1 cells so a square spans at most two blocks.
    level_of = [int(np.ceil(np.log2(2 * h + 1))) for h in half_cells]
    pyr = _Pyramid(dsm.z_m, max(level_of))

    bearing = np.radians(azimuths[None, :] - conv[:, None])  # grid bearings (n, a)
    row0, col0 = dsm.pixel(x, y)
    n, a = x.size, azimuths.size
    rows = np.repeat(row0, a)
    cols = np.repeat(col0, a)
    drow = (np.cos(bearing) / dsm.transform.e).ravel()
    dcol = (np.sin(bearing) / dsm.transform.a).ravel()
    zr = np.repeat(z0, a)
    tan_best = np.empty(n * a)
    first_bad = np.empty(n * a, dtype=np.int64)
    per_chunk = max(a, (chunk_rays // a) * a)
    for start in range(0, n * a, per_chunk):
        if cancel is not None and cancel.is_set():
            raise CancelledError("horizon computation cancelled")
        sl = slice(start, min(start + per_chunk, n * a))
        tan_best[sl], first_bad[sl] = _trace_chunk(
            dsm, pyr, rows[sl], cols[sl], drow[sl], dcol[sl], zr[sl], n_steps, step_m,
            top_level, level_of, half_cells,
        )
        if progress is not None:
            progress(sl.stop / (n * a), f"horizon masks: {sl.stop // a}/{n} samples")
    covered = np.minimum((first_bad - 1) * step_m, max_distance_m)
    horizon = np.degrees(np.arctan(tan_best))
    horizon[(first_bad <= 1) | ~np.isfinite(zr)] = np.nan
    return HorizonMasks(
        azimuths_deg=azimuths,
        horizon_deg=horizon.reshape(n, a),
        covered_m=np.where(np.isfinite(zr), covered, 0.0).reshape(n, a),
        convergence_deg=np.array(conv),
        max_distance_m=float(max_distance_m),
        step_m=step_m,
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
