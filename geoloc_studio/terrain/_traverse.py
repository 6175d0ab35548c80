"""Numba kernel of the horizon: exact cell traversal of rays through a DSM grid.

Imported only inside :func:`geoloc_studio.terrain.horizon.horizon_masks`, so that
``import geoloc_studio`` does not load numba (and does not trigger JIT compilation).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

_JIT = dict(cache=True, fastmath=False, error_model="numpy")


@njit(**_JIT)
def block_max(z_m, factor: int):
    """Max of ``z_m`` per ``factor`` x ``factor`` block; +inf where a block holds nan or runs off the grid.

    +inf makes such blocks impossible to jump over, so the traversal finds the first nodata
    cell and the grid edge exactly. Applied to its own output it builds the next level.
    """
    nr, nc = z_m.shape
    br, bc = (nr + factor - 1) // factor, (nc + factor - 1) // factor
    out = np.full((br, bc), -np.inf)
    for bi in range(br):
        for bj in range(bc):
            if (bi + 1) * factor > nr or (bj + 1) * factor > nc:
                out[bi, bj] = np.inf
                continue
            m = -np.inf
            for i in range(bi * factor, (bi + 1) * factor):
                for j in range(bj * factor, (bj + 1) * factor):
                    v = z_m[i, j]
                    if math.isnan(v):
                        m = np.inf
                    elif v > m:
                        m = v
            out[bi, bj] = m
    return out


@njit(**_JIT)
def _next_boundary(k: int, step: int, origin: float, inv_slope: float) -> float:
    """Distance along the ray at which it leaves index ``k`` of one axis (step -1, 0 or +1)."""
    if step == 0:
        return np.inf
    return ((k + 1 if step > 0 else k) - origin) * inv_slope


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
def _jump(bmax, shift, i, j, sr, sc, row0, col0, drow, dcol, inv_r, inv_c, t_in, max_d, z0, inv_2r, best, coverage_only):
    """Try to jump over the block of ``bmax`` (side 2**shift cells) the ray has just entered at ``t_in``.

    Returns (jumped, distance of the block exit, cell entered there). A block is jumped when
    it holds no nodata and either nothing needs scoring any more or its max height cannot
    beat ``best`` anywhere inside it.
    """
    bi, bj = i >> shift, j >> shift
    bm = bmax[bi, bj]
    if not bm < np.inf or not t_in > 0.0:  # t_in is 0 (or -0) when the antenna sits on the block's edge
        return False, t_in, i, j
    size = 1 << shift
    tb_r = _next_boundary((bi + 1) * size - 1 if sr > 0 else bi * size, sr, row0, inv_r)
    tb_c = _next_boundary((bj + 1) * size - 1 if sc > 0 else bj * size, sc, col0, inv_c)
    t_exit = min(tb_r, tb_c)
    if not coverage_only:
        c = bm - z0
        # Upper bound of c / d - d / 2R over the block's stretch [t_in, t_exit] of the ray.
        bound = c / t_in - t_in * inv_2r if c > 0.0 else c / min(t_exit, max_d) - t_in * inv_2r
        if bound > best:
            return False, t_in, i, j
    if tb_r <= tb_c:
        i = (bi + 1) * size if sr > 0 else bi * size - 1
    else:
        i = min(max(int(math.floor(row0 + drow * t_exit)), bi * size), (bi + 1) * size - 1)
    if tb_c <= tb_r:
        j = (bj + 1) * size if sc > 0 else bj * size - 1
    else:
        j = min(max(int(math.floor(col0 + dcol * t_exit)), bj * size), (bj + 1) * size - 1)
    return True, t_exit, i, j


@njit(**_JIT)
def _trace(z_m, bmax1, shift1, bmax2, shift2, top_m, row0, col0, drow, dcol, z0, max_d, inv_2r):
    """(best tangent, covered distance) of one ray; see :func:`trace_rays`."""
    nr, nc = z_m.shape
    i, j = int(math.floor(row0)), int(math.floor(col0))
    if i < 0 or i >= nr or j < 0 or j >= nc:
        return -np.inf, 0.0
    sr = 1 if drow > 0 else (-1 if drow < 0 else 0)
    sc = 1 if dcol > 0 else (-1 if dcol < 0 else 0)
    inv_r = 1.0 / drow if sr != 0 else 0.0
    inv_c = 1.0 / dcol if sc != 0 else 0.0
    t_r = _next_boundary(i, sr, row0, inv_r)
    t_c = _next_boundary(j, sc, col0, inv_c)
    t_in = 0.0
    best = -np.inf
    coverage_only = False  # nothing further can beat `best`: only nodata still matters
    c_top = top_m - z0
    t_stop = np.inf
    b1i, b1j, b2i, b2j = i >> shift1, j >> shift1, i >> shift2, j >> shift2  # the antenna's blocks are scored
    while t_in < max_d:
        if i < 0 or i >= nr or j < 0 or j >= nc:
            return best, t_in
        jumped = False
        if i >> shift2 != b2i or j >> shift2 != b2j:
            b2i, b2j = i >> shift2, j >> shift2
            jumped, t_new, i, j = _jump(bmax2, shift2, i, j, sr, sc, row0, col0, drow, dcol, inv_r, inv_c, t_in,
                                        max_d, z0, inv_2r, best, coverage_only)
        if not jumped and (i >> shift1 != b1i or j >> shift1 != b1j):
            b1i, b1j = i >> shift1, j >> shift1
            jumped, t_new, i, j = _jump(bmax1, shift1, i, j, sr, sc, row0, col0, drow, dcol, inv_r, inv_c, t_in,
                                        max_d, z0, inv_2r, best, coverage_only)
        if jumped:
            t_in = t_new
            t_r = _next_boundary(i, sr, row0, inv_r)
            t_c = _next_boundary(j, sc, col0, inv_c)
            continue
        t_out = min(t_r, t_c)
        if t_out > t_in:  # a cell touched for zero length (antenna on its edge) holds nothing
            zc = z_m[i, j]
            if math.isnan(zc):
                return best, t_in
            if not coverage_only:
                c = zc - z0
                if c >= 0.0 or best < 0.0:  # a top below the eye has a negative tangent
                    f = _cell_tangent(c, t_in, min(t_out, max_d), inv_2r)
                    if f > best:
                        best = f
                        # Beyond t_stop even the highest surface of the grid would not rise above best.
                        if c_top > 0.0:
                            t_stop = c_top / best if best > 0.0 else np.inf
                        else:
                            t_stop = 0.0 if c_top / max_d <= best else np.inf
                coverage_only = t_out >= t_stop
        # A tie is a corner crossing: the two cells touched at one point contribute nothing.
        if t_r <= t_c:
            i += sr
            t_r = _next_boundary(i, sr, row0, inv_r)
        if t_c <= t_out:
            j += sc
            t_c = _next_boundary(j, sc, col0, inv_c)
        t_in = t_out
    return best, max_d


@njit(cache=True, parallel=True, fastmath=False, error_model="numpy")
def trace_rays(z_m, bmax1, shift1, bmax2, shift2, top_m, row0, col0, drow, dcol, z0, max_d, inv_2r,
               best_out, covered_out):
    """Trace rays in pixel space, parametrised by distance in metres.

    Ray k is at (row0 + drow * t, col0 + dcol * t) at distance t; cell (i, j) spans
    [i, i+1) x [j, j+1). Every cell the ray crosses up to ``max_d`` is visited (Amanatides-Woo)
    and scored with :func:`_cell_tangent`, until the first nodata cell or the grid edge
    (``covered_out``). Blocks of ``bmax1`` / ``bmax2`` (``block_max`` levels of 2**shift cells)
    whose max cannot beat the best tangent so far are jumped over; once no surface up to
    ``top_m`` beyond the current distance could, only blocks holding nodata are entered.
    """
    for k in prange(row0.size):
        best_out[k], covered_out[k] = _trace(z_m, bmax1, shift1, bmax2, shift2, top_m, row0[k], col0[k], drow[k],
                                             dcol[k], z0[k], max_d, inv_2r)
