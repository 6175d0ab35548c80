"""Where things lie along the route: the one owner of projecting points onto the centreline,
placing frames on it in time, and the rule for which GNSS fixes may place them.

Drives (coverage), mapping (keyframes, georeferencing, cleanup, relocalisation) and the app all
use these, so a frame has the same chainage wherever it is shown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Long route segments are cut into pieces of at most this length for the nearest-segment search;
# a piece's points then lie within half of it from its midpoint, which bounds the search error.
_PIECE_M = 5.0
# What places a frame on the route for a map build (and so for coverage): fixes at or below this
# sigma, this close to the route, and "backed" where such fixes lie this close in time.
PLACE_MAX_SIGMA_H_M = 0.3
PLACE_MAX_LATERAL_M = 15.0
PLACE_MAX_FIX_GAP_S = 1.0


@dataclass
class RouteProjection:
    """Points projected onto the route polyline (working CRS metres), each array (n,) or (n, 2)."""

    chainage_m: np.ndarray  # along the route, at the foot of the perpendicular
    lateral_m: np.ndarray  # signed offset, + to the right of the direction of travel
    distance_m: np.ndarray  # distance to the route: |lateral_m|, or to an end point beyond the route
    segment: np.ndarray  # index i of the route segment (route_xy_m[i], route_xy_m[i + 1]) the foot lies on
    normal_xy: np.ndarray  # (n, 2) unit normal of that segment pointing to the right of travel


def vertex_chainage_m(route_xy_m: np.ndarray) -> np.ndarray:
    """Chainage of each vertex of the polyline ``route_xy_m`` (n, 2): 0 at the first, then the
    cumulative length of the segments before it."""
    d = np.diff(np.asarray(route_xy_m, float), axis=0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])


def project_onto_route(xy_m: np.ndarray, route_xy_m: np.ndarray, route_chainage_m: np.ndarray | None = None,
                       candidates: int = 8) -> RouteProjection:
    """The exact nearest point of the route polyline for every point of ``xy_m`` (n, 2).

    ``route_chainage_m`` (m,) is the chainage of the route vertices (default: their cumulative
    length). Ties between segments go to the lower segment index. The search looks at the
    ``candidates`` nearest route pieces of a k-d tree and proves the answer exact with a distance
    bound; points where the bound does not hold (far from the route) are searched exhaustively.
    """
    from scipy.spatial import cKDTree

    p = np.atleast_2d(np.asarray(xy_m, float))[:, :2]
    route = np.asarray(route_xy_m, float)
    a_all, d_all = route[:-1], route[1:] - route[:-1]
    length_all = np.hypot(d_all[:, 0], d_all[:, 1])
    keep = np.flatnonzero(length_all > 1e-9)  # repeated vertices make no segment
    a, d, length = a_all[keep], d_all[keep], length_all[keep]
    n = len(p)
    if n == 0 or len(keep) == 0:
        empty = np.full(n, np.nan)
        return RouteProjection(empty, empty.copy(), empty.copy(), np.zeros(n, int), np.full((n, 2), np.nan))

    pieces = np.maximum(1, np.ceil(length / _PIECE_M)).astype(int)
    seg_of = np.repeat(np.arange(len(length)), pieces)
    frac = (np.concatenate([np.arange(k) for k in pieces]) + 0.5) / np.repeat(pieces, pieces)
    half_piece_m = float((length / pieces).max()) / 2.0
    k = min(candidates, len(seg_of))
    mid_dist, idx = cKDTree(a[seg_of] + d[seg_of] * frac[:, None]).query(p, k=k)
    mid_dist, idx = np.asarray(mid_dist).reshape(n, k), np.asarray(idx).reshape(n, k)
    segs = np.sort(seg_of[idx], axis=1)  # ascending index: argmin's first minimum is the lowest segment
    t, dist = _feet(p, a, d, length, segs)
    j = np.argmin(dist, axis=1)
    rows = np.arange(n)
    best_seg, best_t, best = segs[rows, j], t[rows, j], dist[rows, j]
    # A segment with no piece among the candidates is at least (k-th midpoint distance - half a
    # piece) away. Without k pieces beyond the answer (k = all pieces) the search was exhaustive.
    unsure = (best > mid_dist[:, -1] - half_piece_m) if k < len(seg_of) else np.zeros(n, bool)
    if unsure.any():
        every = np.broadcast_to(np.arange(len(length)), (int(unsure.sum()), len(length)))
        t_u, dist_u = _feet(p[unsure], a, d, length, every)
        j_u = np.argmin(dist_u, axis=1)
        r_u = np.arange(len(j_u))
        best_seg[unsure], best_t[unsure], best[unsure] = j_u, t_u[r_u, j_u], dist_u[r_u, j_u]

    u = d[best_seg] / length[best_seg, None]
    normal = np.stack([u[:, 1], -u[:, 0]], axis=1)
    foot = a[best_seg] + d[best_seg] * best_t[:, None]
    lateral = ((p - foot) * normal).sum(axis=1)
    vertex = keep[best_seg]  # back to the polyline's own segment numbering
    if route_chainage_m is None:
        cum = np.concatenate([[0.0], np.cumsum(length_all)])
    else:
        cum = np.asarray(route_chainage_m, float)
    chainage = cum[vertex] + best_t * (cum[vertex + 1] - cum[vertex])
    return RouteProjection(chainage, lateral, best, vertex, normal)


def _feet(p: np.ndarray, a: np.ndarray, d: np.ndarray, length: np.ndarray, segs: np.ndarray):
    """Foot parameter t in [0, 1] and distance from each point to each of its segments ``segs`` (n, k)."""
    ap = p[:, None, :] - a[segs]
    t = np.clip(np.einsum("nkj,nkj->nk", ap, d[segs]) / (length[segs] ** 2), 0.0, 1.0)
    off = ap - d[segs] * t[..., None]
    return t, np.hypot(off[..., 0], off[..., 1])


def good_fixes(status: np.ndarray, sigma_h_m: np.ndarray, max_sigma_h_m: float,
               unknown_sigma_ok: bool = False) -> np.ndarray:
    """The one rule for a fix good enough to place frames: a position (status >= 0) whose
    reported horizontal sigma is at most ``max_sigma_h_m``. A fix that reports no sigma (nan,
    inf) counts only with ``unknown_sigma_ok``: enough to say where a drive went (coverage),
    not to georeference a map."""
    sigma = np.asarray(sigma_h_m, float)
    known = np.isfinite(sigma)
    return (np.asarray(status) >= 0) & np.where(known, sigma <= max_sigma_h_m, unknown_sigma_ok)


def place_in_time(frame_stamps_s: np.ndarray, fix_stamps_s: np.ndarray, fix_chainage_m: np.ndarray,
                  max_fix_gap_s: float = math.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chainage of each frame, interpolated in time between the fixes' chainages.

    Returns ``(chainage_m, inside, backed)``: ``inside`` where the frame lies within the fixes'
    time span (outside it the chainage is held at the end value), ``backed`` where fixes lie
    within ``max_fix_gap_s`` on both sides. Inside but not backed, the time interpolation only
    places the frame (segment membership): it bridges the GNSS-denied stretches.
    """
    t = np.asarray(frame_stamps_s, float)
    if len(fix_stamps_s) == 0:
        none = np.zeros(len(t), bool)
        return np.full(len(t), np.nan), none, none.copy()
    order = np.argsort(fix_stamps_s)
    ft, fc = np.asarray(fix_stamps_s, float)[order], np.asarray(fix_chainage_m, float)[order]
    chain = np.interp(t, ft, fc)
    inside = (t >= ft[0]) & (t <= ft[-1])
    hi = np.clip(np.searchsorted(ft, t), 0, len(ft) - 1)
    lo = np.clip(hi - 1, 0, len(ft) - 1)
    gap_before = np.where(ft[lo] <= t, t - ft[lo], np.inf)
    gap_before = np.minimum(gap_before, np.where(ft[hi] <= t, t - ft[hi], np.inf))
    gap_after = np.where(ft[hi] >= t, ft[hi] - t, np.inf)
    backed = (gap_before <= max_fix_gap_s) & (gap_after <= max_fix_gap_s)
    return chain, inside, backed
