"""Reference horizons for tests and benchmarks: the obvious ray march, a brute-force cell-block
horizon (what the fast traversal must equal), and the exact polygon one."""

from __future__ import annotations

import numpy as np

from geoloc_studio.terrain.dsm import DsmWindow
from geoloc_studio.terrain.horizon import EARTH_RADIUS_M, curvature_drop_m


def march_horizon_deg(dsm: DsmWindow, x_m: float, y_m: float, z0_m: float, azimuths_deg, convergence_deg: float,
                      max_distance_m: float = 500.0, step_m: float = 0.5) -> np.ndarray:
    """Horizon of one point by marching every ray at ``step_m`` with nearest-cell heights.

    The baseline the fast scheme must match: one numpy array of (azimuths, steps) per point.
    Samples without data are skipped; nan if a ray has none.
    """
    d = np.arange(1, int(np.floor(max_distance_m / step_m + 1e-9)) + 1) * step_m
    bearing = np.radians(np.asarray(azimuths_deg, dtype=float) - convergence_deg)
    row0, col0 = dsm.pixel(x_m, y_m)
    rows = row0 + np.cos(bearing)[:, None] * d / dsm.transform.e
    cols = col0 + np.sin(bearing)[:, None] * d / dsm.transform.a
    r, c = np.floor(rows).astype(np.int64), np.floor(cols).astype(np.int64)
    nr, nc = dsm.z_m.shape
    inside = (r >= 0) & (r < nr) & (c >= 0) & (c < nc)
    z = np.full(r.shape, np.nan, dtype=np.float64)
    z[inside] = dsm.z_m[r[inside], c[inside]]
    # The march stops at the first sample without data, like covered_m.
    seen = np.cumsum(np.isnan(z), axis=1) == 0
    tan = np.where(seen, (z - z0_m - curvature_drop_m(d)) / d, -np.inf)
    best = tan.max(axis=1)
    return np.where(np.isfinite(best), np.degrees(np.arctan(best)), np.nan)


def cell_block_horizon_deg(dsm: DsmWindow, x_m: float, y_m: float, z0_m: float, azimuths_deg,
                           convergence_deg: float, max_distance_m: float = 500.0) -> tuple[np.ndarray, np.ndarray]:
    """(horizon_deg, covered_m) of one point over the DSM taken as solid flat-topped cell blocks.

    Brute force in plain numpy: every cell of the grid is intersected with each ray (slab
    method); a cell counts when the ray runs through it for a positive length. Its score is the
    highest ``(z - z0) / d - d / 2R`` over its stretch [t0, t1] of the ray (``d = t0`` for a
    top above the eye, ``sqrt(2 R (z0 - z))`` clipped to the stretch below it). The ray stops at
    the first nodata cell or the grid edge. Slow: for checking the fast traversal on a few rays.
    """
    nr, nc = dsm.z_m.shape
    row0, col0 = dsm.pixel(x_m, y_m)
    z = dsm.z_m.astype(np.float64)
    two_r = 2.0 * EARTH_RADIUS_M
    horizon, covered = [], []
    for bearing in np.radians(np.asarray(azimuths_deg, dtype=float) - convergence_deg):
        drow, dcol = np.cos(bearing) / dsm.transform.e, np.sin(bearing) / dsm.transform.a
        lo_r, hi_r = _slabs(np.arange(nr), row0, drow)
        lo_c, hi_c = _slabs(np.arange(nc), col0, dcol)
        t0 = np.maximum(np.maximum(lo_r[:, None], lo_c[None, :]), 0.0)
        t1 = np.minimum(np.minimum(hi_r[:, None], hi_c[None, :]), max_distance_m)
        crossed = t1 > t0
        t_edge = min(hi_r.max(), hi_c.max(), max_distance_m)  # where the ray leaves the grid
        bad = crossed & np.isnan(z)
        cover = min(t0[bad].min(), t_edge) if bad.any() else t_edge
        use = crossed & ~bad & (t0 < cover)
        c, a, b = z[use] - z0_m, t0[use], t1[use]
        d = np.where(c >= 0, a, np.clip(np.sqrt(np.maximum(-c, 0.0) * two_r), a, b))
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(d > 0, c / d - d / two_r, np.where(c >= 0, np.inf, -np.inf))
        horizon.append(np.degrees(np.arctan(f.max())) if f.size and cover > 0 else np.nan)
        covered.append(max(cover, 0.0))
    return np.array(horizon), np.array(covered)


def _slabs(index, origin, slope):
    """Distances at which a ray origin + slope * t enters and leaves [index, index + 1) of one axis."""
    if slope == 0:
        inside = (index <= origin) & (origin < index + 1)
        return np.where(inside, -np.inf, np.inf), np.where(inside, np.inf, -np.inf)
    a, b = (index - origin) / slope, (index + 1 - origin) / slope
    return np.minimum(a, b), np.maximum(a, b)


def polygon_horizon_deg(rings_xy: list[np.ndarray], roof_z_m, x_m: float, y_m: float, z0_m: float, azimuths_deg,
                        convergence_deg: float, max_distance_m: float = 500.0, floor_z_m: float | None = None) -> np.ndarray:
    """Exact horizon of one point over extruded polygons (flat roofs at ``roof_z_m``).

    Each ray is intersected analytically with every polygon edge; an edge hit at distance
    ``d`` is a wall top at ``atan((roof - z0 - d^2/2R) / d)``, and the highest wins (a roof's
    highest point seen from outside is its nearest edge). ``floor_z_m`` adds flat ground seen
    to ``max_distance_m``. Azimuths are true; ``convergence_deg`` turns them into grid bearings.
    """
    starts, ends, tops = [], [], []
    for ring, top in zip(rings_xy, np.broadcast_to(roof_z_m, (len(rings_xy),))):
        ring = np.asarray(ring, dtype=float)
        starts.append(ring)
        ends.append(np.roll(ring, -1, axis=0))
        tops.append(np.full(len(ring), float(top)))
    a = np.concatenate(starts) - (x_m, y_m)
    b = np.concatenate(ends) - (x_m, y_m)
    top = np.concatenate(tops)
    near = np.minimum(np.hypot(*a.T), np.hypot(*b.T)) <= max_distance_m + np.hypot(*(b - a).T)
    a, b, top = a[near], b[near], top[near]
    bearing = np.radians(np.asarray(azimuths_deg, dtype=float) - convergence_deg)
    ux, uy = np.sin(bearing)[:, None], np.cos(bearing)[:, None]
    ex, ey = (b - a).T
    ax, ay = a.T
    # Solve d*u = a + s*(b - a) for d (along the ray) and s (along the edge).
    den = ux * ey - uy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        d = (ax * ey - ay * ex) / den
        s = (ax * uy - ay * ux) / den
    hit = (np.abs(den) > 1e-12) & (s >= 0) & (s <= 1) & (d > 1e-9) & (d <= max_distance_m)
    with np.errstate(divide="ignore", invalid="ignore"):
        tan = np.where(hit, (top - z0_m - curvature_drop_m(d)) / d, -np.inf)
    best = tan.max(axis=1) if tan.shape[1] else np.full(len(bearing), -np.inf)
    if floor_z_m is not None:
        best = np.maximum(best, (floor_z_m - z0_m - curvature_drop_m(max_distance_m)) / max_distance_m)
    return np.degrees(np.arctan(best))
