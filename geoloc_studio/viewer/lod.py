"""Level of detail: share a point budget between tiles, nearest tiles first, and cut messages.

Each tile's points are stored in a fixed pseudo-random order (:func:`lod_order`), so the first
``k`` points of a tile are an even subsample of it at any ``k`` and a larger budget only adds
points. :func:`allocate` gives every tile a share that falls off with its distance from the
focus; :func:`chunks` keeps each websocket message far below viser's 50 MB cap.
"""

from __future__ import annotations

import zlib

import numpy as np

#: Bytes a point costs on the wire: float32 x y z + uint8 r g b.
BYTES_PER_POINT = 15
#: Most points in one point-cloud message (~7.5 MB): viser refuses messages over 50 MB.
MAX_POINTS_PER_MESSAGE = 500_000
#: Tiles within this distance of the focus keep their full share; beyond, it falls as 1/distance.
FULL_DETAIL_M = 60.0


def lod_order(n: int, key: str) -> np.ndarray:
    """A permutation of ``range(n)`` fixed by ``key`` (a tile's name): prefixes are even subsamples."""
    return np.random.default_rng(zlib.crc32(key.encode())).permutation(n)


def allocate(counts: np.ndarray, distances_m: np.ndarray, budget: int, full_detail_m: float = FULL_DETAIL_M) -> np.ndarray:
    """Points to draw per tile: at most ``budget`` in all, at most each tile's count.

    Tile ``i`` gets ``min(count_i, q * w_i * count_i)`` with ``w_i = min(1, full_detail_m / d_i)``
    and the largest ``q`` that fits the budget (found by bisection), so near tiles are drawn
    densest and every tile keeps some points. Without a budget problem (total <= budget) all
    points are drawn.
    """
    counts = np.asarray(counts, np.int64)
    if counts.sum() <= budget:
        return counts.copy()
    if budget <= 0:
        return np.zeros_like(counts)
    w = np.minimum(1.0, full_detail_m / np.maximum(np.asarray(distances_m, np.float64), 1e-9))

    def take(q: float) -> np.ndarray:
        return np.minimum(counts, np.floor(q * w * counts).astype(np.int64))

    lo, hi = 0.0, 1.0 / max(w.min(), 1e-12)
    for _ in range(60):
        mid = (lo + hi) / 2
        if take(mid).sum() <= budget:
            lo = mid
        else:
            hi = mid
    out = take(lo)
    # Hand the few points the floor() left over to the nearest tiles that still have some.
    spare = int(budget - out.sum())
    for i in np.argsort(distances_m, kind="stable"):
        if spare <= 0:
            break
        extra = min(spare, int(counts[i] - out[i]))
        out[i] += extra
        spare -= extra
    return out


def chunks(n: int, max_points: int = MAX_POINTS_PER_MESSAGE) -> list[slice]:
    """Slices cutting ``n`` points into messages of at most ``max_points``."""
    return [slice(s, min(s + max_points, n)) for s in range(0, n, max_points)] or [slice(0, 0)]


def tile_distances_m(centres_xy_m: np.ndarray, focus_xy_m: np.ndarray | None) -> np.ndarray:
    """Horizontal distance of each tile centre from the focus (zeros without a focus)."""
    c = np.asarray(centres_xy_m, np.float64).reshape(-1, 2)
    if focus_xy_m is None:
        return np.zeros(len(c))
    return np.hypot(*(c - np.asarray(focus_xy_m, np.float64)[:2]).T)
