"""Reference horizons for tests and benchmarks: the obvious ray march, and the exact polygon one."""

from __future__ import annotations

import numpy as np

from geoloc_studio.terrain.dsm import DsmWindow
from geoloc_studio.terrain.horizon import curvature_drop_m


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
