"""Numba kernel of the horizon: exact cell traversal of rays through a DSM grid.

Imported only inside :func:`geoloc_studio.terrain.horizon.horizon_masks`, so that
``import geoloc_studio`` does not load numba (and does not trigger JIT compilation).
"""

from __future__ import annotations

import math
import os

import numpy as np

# Idle OpenMP workers sleep instead of spinning (unless the user chose otherwise): on a busy
# 2-core machine the spinning took the CPU from the numpy code between kernel calls (measured
# 30 ms -> 22 ms for 120 sample points). libgomp reads this when numba first loads it.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from numba import njit, prange

_JIT = {"cache": True, "fastmath": False, "error_model": "numpy"}


@njit(**_JIT)
def _leave(b: int, size: int, step: int, origin: float, inv_slope: float) -> float:
    """Distance along the ray at which it leaves block ``b`` (of ``size`` cells) of one axis."""
    if step == 0:
        return np.inf
    return (((b + 1) * size if step > 0 else b * size) - origin) * inv_slope


@njit(**_JIT)
def _cell_tangent(c: float, t_in: float, t_end: float, inv_2r: float) -> float:
    """Highest tangent of a flat block top ``c`` metres above the eye over distances [t_in, t_end].

    tan(d) = c / d - d / (2 R) falls with d when c >= 0 (the entry distance wins) and is
    concave when c < 0, peaking at d* = sqrt(-2 R c): the maximum is at d* clipped to the
    interval. The value is exact for the cell taken as a solid block.
    """
    if c >= 0.0:
        d = t_in
    else:
        d = min(max(math.sqrt(-c / inv_2r), t_in), t_end)
    if d <= 0.0:
        return np.inf if c >= 0.0 else -np.inf
    return c / d - d * inv_2r


@njit(**_JIT)
def _skippable(bm: float, z0: float, t_in: float, t_exit: float, max_d: float, inv_2r: float, best: float,
               coverage_only: bool) -> bool:
    """Whether a block of max height ``bm``, crossed over [t_in, t_exit], can be jumped over.

    Never when it holds nodata (+inf) or at the antenna (t_in 0); always once nothing can beat
    ``best``; else when c / d - d / 2R <= best all over it: c / t_in - t_in / 2R if c > 0,
    c / t_exit - t_in / 2R if not (compared without dividing).
    """
    if not bm < np.inf or not t_in > 0.0:
        return False
    if coverage_only:
        return True
    c = bm - z0
    return c <= (best + t_in * inv_2r) * (t_in if c > 0.0 else min(t_exit, max_d))


@njit(**_JIT)
def _trace(z_m, bmax1, shift1, bmax2, shift2, top_m, row0, col0, drow, dcol, z0, max_d, inv_2r, floor):
    """(best tangent, covered distance) of one ray, looking only for tangents above ``floor``
    (``floor`` itself if none is); see :func:`trace_rays`."""
    nr, nc = z_m.shape
    nbr, nbc = bmax1.shape
    size1, size2 = 1 << shift1, 1 << shift2
    ratio = shift2 - shift1
    i, j = int(math.floor(row0)), int(math.floor(col0))
    if i < 0 or i >= nr or j < 0 or j >= nc:
        return -np.inf, 0.0
    sr = 1 if drow > 0 else (-1 if drow < 0 else 0)
    sc = 1 if dcol > 0 else (-1 if dcol < 0 else 0)
    inv_r = 1.0 / drow if sr != 0 else 0.0
    inv_c = 1.0 / dcol if sc != 0 else 0.0
    dt_r, dt_c = abs(inv_r), abs(inv_c)  # distance between successive row / column boundaries
    t_r = _leave(i, 1, sr, row0, inv_r)
    t_c = _leave(j, 1, sc, col0, inv_c)
    t_in = 0.0
    best = floor
    coverage_only = False  # nothing further can beat `best`: only nodata still matters
    c_top = top_m - z0
    t_stop = np.inf
    b1i, b1j, b2i, b2j = i >> shift1, j >> shift1, i >> shift2, j >> shift2  # the antenna's blocks are scored
    while t_in < max_d:
        if i < 0 or i >= nr or j < 0 or j >= nc:
            return best, t_in
        if i >> shift1 != b1i or j >> shift1 != b1j:
            # Entering a new block at t_in: walk whole blocks for as long as they can be jumped.
            bi, bj = i >> shift1, j >> shift1
            tb_r = _leave(bi, size1, sr, row0, inv_r)
            tb_c = _leave(bj, size1, sc, col0, inv_c)
            moved = False
            while True:
                if bi < 0 or bi >= nbr or bj < 0 or bj >= nbc:  # past a full block at the grid's edge
                    return best, t_in
                if bi >> ratio != b2i or bj >> ratio != b2j:
                    b2i, b2j = bi >> ratio, bj >> ratio
                    e_r = _leave(b2i, size2, sr, row0, inv_r)
                    e_c = _leave(b2j, size2, sc, col0, inv_c)
                    t_exit = min(e_r, e_c)
                    if _skippable(bmax2[b2i, b2j], z0, t_in, t_exit, max_d, inv_2r, best, coverage_only):
                        if t_exit >= max_d:
                            return best, max_d
                        lo_i, lo_j = b2i << ratio, b2j << ratio
                        bi = min(max(int(math.floor((row0 + drow * t_exit) / size1)), lo_i), lo_i + (1 << ratio) - 1)
                        bj = min(max(int(math.floor((col0 + dcol * t_exit) / size1)), lo_j), lo_j + (1 << ratio) - 1)
                        if e_r <= t_exit:
                            bi = lo_i + (1 << ratio) if sr > 0 else lo_i - 1
                        if e_c <= t_exit:
                            bj = lo_j + (1 << ratio) if sc > 0 else lo_j - 1
                        tb_r = _leave(bi, size1, sr, row0, inv_r)
                        tb_c = _leave(bj, size1, sc, col0, inv_c)
                        t_in = t_exit
                        moved = True
                        continue
                t_exit = min(tb_r, tb_c)
                if not _skippable(bmax1[bi, bj], z0, t_in, t_exit, max_d, inv_2r, best, coverage_only):
                    break
                if t_exit >= max_d:
                    return best, max_d
                # A tie is a block corner: both indices move.
                if tb_r <= t_exit:
                    bi += sr
                    tb_r += dt_r * size1
                if tb_c <= t_exit:
                    bj += sc
                    tb_c += dt_c * size1
                t_in = t_exit
                moved = True
            b1i, b1j = bi, bj
            if moved:
                # Back to cells: the one where the ray enters block (bi, bj) at t_in.
                i = min(max(int(math.floor(row0 + drow * t_in)), bi * size1), bi * size1 + size1 - 1)
                j = min(max(int(math.floor(col0 + dcol * t_in)), bj * size1), bj * size1 + size1 - 1)
                t_r = _leave(i, 1, sr, row0, inv_r)
                t_c = _leave(j, 1, sc, col0, inv_c)
                continue
        t_out = min(t_r, t_c)
        if t_out > t_in:  # a cell touched for zero length (antenna on its edge) holds nothing
            zc = z_m[i, j]
            if math.isnan(zc):
                return best, t_in
            if not coverage_only:
                c = zc - z0
                improved = False
                if c >= 0.0 and t_in > 0.0:
                    # c / t_in - t_in / 2R > best, without the division on every cell
                    if c - t_in * t_in * inv_2r > best * t_in:
                        best = c / t_in - t_in * inv_2r
                        improved = True
                elif best < 0.0 or t_in <= 0.0:  # a top below the eye has a negative tangent
                    f = _cell_tangent(c, t_in, min(t_out, max_d), inv_2r)
                    if f > best:
                        best = f
                        improved = True
                if improved:
                    # Beyond t_stop even the highest surface of the grid would not rise above best.
                    if c_top > 0.0:
                        t_stop = c_top / best if best > 0.0 else np.inf
                    else:
                        t_stop = 0.0 if c_top / max_d <= best else np.inf
                coverage_only = t_out >= t_stop
        # Boundaries advance by a constant step (exact values are restored after every jump).
        # A tie is a corner crossing: both indices move and the two cells touched at one
        # point contribute nothing.
        if t_r <= t_out:
            i += sr
            t_r += dt_r
        if t_c <= t_out:
            j += sc
            t_c += dt_c
        t_in = t_out
    return best, max_d


@njit(parallel=True, **_JIT)
def trace_rays(z_m, bmax1, shift1, bmax2, shift2, top_m, row0, col0, drow, dcol, z0, max_d, inv_2r,
               best_out, covered_out, negatives):
    """Trace rays in pixel space, parametrised by distance in metres.

    Ray k is at (row0 + drow * t, col0 + dcol * t) at distance t; cell (i, j) spans
    [i, i+1) x [j, j+1). Every cell the ray crosses up to ``max_d`` is visited (Amanatides-Woo)
    and scored with :func:`_cell_tangent`, until the first nodata cell or the grid edge
    (``covered_out``). Blocks of ``bmax1`` / ``bmax2`` (``block_max`` levels of 2**shift cells,
    bmax2 pooled from bmax1) whose max cannot beat the best tangent so far are jumped over;
    once no surface up to ``top_m`` beyond the current distance could, only blocks holding
    nodata are entered. Without ``negatives`` a ray with nothing above the eye gets tangent 0
    (its exact negative horizon costs a walk over every cell to ``max_d``).
    """
    for k in prange(row0.size):
        # Most rays meet something above the eye: looking for positive tangents first lets every
        # block below the eye (the road around the antenna) be jumped. Rays that find none are
        # traced again for the best negative one.
        best, covered = _trace(z_m, bmax1, shift1, bmax2, shift2, top_m, row0[k], col0[k], drow[k], dcol[k], z0[k],
                               max_d, inv_2r, 0.0)
        if negatives and not best > 0.0:
            best, covered = _trace(z_m, bmax1, shift1, bmax2, shift2, top_m, row0[k], col0[k], drow[k], dcol[k],
                                   z0[k], max_d, inv_2r, -np.inf)
        best_out[k], covered_out[k] = best, covered
