"""Usable satellites and PDOP of many nearby points from directions shared per small cell.

The route forecast computes every satellite's direction from every sample
(:func:`geoloc_studio.forecast.visibility.visible_and_dop`): 289 epochs x 134 satellites of
topocentric rotations, arctangents and a (3, n, e, s) DOP, ~10 ms of CPU per sample. At GNSS
range (>= 19,000 km) a satellite's direction changes by less than 0.01 deg between points a
kilometre apart (parallax <= 1 km / 19,000 km = 0.003 deg, the local vertical turns 0.009 deg),
a few hundredths of the 2 deg azimuth step of the horizon masks. So networks and regions compute
the directions once per ``cell_m`` square cell of samples (at the samples' mean position) and
run one compiled loop over samples x epochs x the satellites above the cut-off: the same mask
test (:func:`geoloc_studio.forecast.visibility.horizon_at_deg`, linear between azimuth steps),
the same DOP with the clocks eliminated (:func:`geoloc_studio.forecast.visibility.dop`, here
in closed form for the 3 x 3 position block) and the same fix rule. ``benchmarks/bench_scale.py``
measures what this costs in denied length against the per-sample engine.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

_JIT = {"cache": True, "fastmath": False, "error_model": "numpy"}

#: Side of the square cell whose samples share satellite directions (<= 0.012 deg off at its corner).
DIRECTION_CELL_M = 1000.0


@dataclass
class SharedSky:
    """Above-cut-off satellites of the selected constellations per direction group and epoch
    (compressed rows: group g, epoch t holds entries ``offsets[g, t]:offsets[g, t + 1]``)."""

    offsets: np.ndarray  # (G, e + 1) int64
    unit: np.ndarray  # (M, 3) float64 east, north, up
    elevation_deg: np.ndarray  # (M,)
    az_index: np.ndarray  # (M,) int64: azimuth step below the satellite's azimuth
    az_frac: np.ndarray  # (M,) position between that step and the next
    clock: np.ndarray  # (M,) int64 receiver-clock group of the satellite


def group_points(x_m: np.ndarray, y_m: np.ndarray, cell_m: float = DIRECTION_CELL_M) -> np.ndarray:
    """(n,) direction-group index of each point: points in one ``cell_m`` square share one group."""
    cells = np.stack([np.floor(np.asarray(x_m) / cell_m), np.floor(np.asarray(y_m) / cell_m)], axis=1)
    return np.unique(cells, axis=0, return_inverse=True)[1].reshape(-1).astype(np.int64)


def shared_sky(lon_deg, lat_deg, height_m, group: np.ndarray, sat_ecef_m: np.ndarray, selected: np.ndarray,
               clock_group: np.ndarray, azimuth_step_deg: float, elevation_cutoff_deg: float) -> SharedSky:
    """Directions at each group's mean position of the selected satellites above the cut-off."""
    from geoloc_studio.satellites.azel import azel_from_enu, topocentric_enu_m

    lon, lat, h = (np.asarray(v, dtype=np.float64) for v in (lon_deg, lat_deg, height_m))
    n_groups = int(group.max()) + 1 if group.size else 0
    count = np.bincount(group, minlength=n_groups)
    h = np.nan_to_num(h, nan=float(np.nanmean(h)) if np.isfinite(h).any() else 0.0)
    # Mean of unit vectors would do as well; the mean of lon/lat is exact enough within a cell.
    ref = [np.bincount(group, weights=v, minlength=n_groups) / count for v in (lon, lat, h)]
    enu = topocentric_enu_m(ref[0], ref[1], ref[2], np.nan_to_num(sat_ecef_m, nan=0.0))  # (3, G, e, s)
    enu /= np.linalg.norm(enu, axis=0)
    az, el = azel_from_enu(enu)
    keep = (enu[2] > np.sin(np.radians(elevation_cutoff_deg))) & selected[None, None, :]
    keep &= np.isfinite(sat_ecef_m).all(axis=-1)[None]  # a failed propagation is no satellite
    g_idx, t_idx, s_idx = np.nonzero(keep)  # row-major: grouped by (group, epoch)
    e = sat_ecef_m.shape[0]
    offsets = np.zeros((n_groups, e + 1), np.int64)
    offsets[:, 1:] = np.cumsum(keep.sum(axis=2), axis=1)
    offsets += np.concatenate([[0], np.cumsum(offsets[:, -1])[:-1]])[:, None]
    pos = np.mod(az[keep], 360.0) / azimuth_step_deg
    base = np.floor(pos)
    return SharedSky(offsets, np.ascontiguousarray(enu[:, g_idx, t_idx, s_idx].T), el[keep].astype(np.float64),
                     base.astype(np.int64), pos - base, np.asarray(clock_group, np.int64)[s_idx])


@njit(parallel=True, **_JIT)
def _usable_and_pdop(horizon_deg, group, offsets, unit, elevation_deg, az_index, az_next, az_frac, clock, n_clocks,
                     usable, pdop):
    n = horizon_deg.shape[0]
    e = offsets.shape[1] - 1
    for i in prange(n):
        g = group[i]
        mask = horizon_deg[i]
        n_c = np.zeros(n_clocks)
        s_c = np.zeros((n_clocks, 3))
        for t in range(e):
            n_c[:] = 0.0
            s_c[:] = 0.0
            xx = xy = xz = yy = yz = zz = 0.0
            count = 0
            for k in range(offsets[g, t], offsets[g, t + 1]):
                h0 = mask[az_index[k]]
                # Without a branch: a hidden satellite adds zeros (x + 0.0 == x, so the sums are
                # the same bits as adding only the visible ones), 2.4x faster than the if.
                v = 1.0 if elevation_deg[k] > h0 + (mask[az_next[k]] - h0) * az_frac[k] else 0.0
                ux, uy, uz = unit[k, 0] * v, unit[k, 1] * v, unit[k, 2] * v
                xx += ux * ux
                xy += ux * uy
                xz += ux * uz
                yy += uy * uy
                yz += uy * uz
                zz += uz * uz
                c = clock[k]
                n_c[c] += v
                s_c[c, 0] += ux
                s_c[c, 1] += uy
                s_c[c, 2] += uz
                count += int(v)
            usable[i, t] = count
            clocks = 0
            for c in range(n_clocks):
                if n_c[c] > 0:
                    clocks += 1
                    w = 1.0 / n_c[c]
                    xx -= s_c[c, 0] * s_c[c, 0] * w
                    xy -= s_c[c, 0] * s_c[c, 1] * w
                    xz -= s_c[c, 0] * s_c[c, 2] * w
                    yy -= s_c[c, 1] * s_c[c, 1] * w
                    yz -= s_c[c, 1] * s_c[c, 2] * w
                    zz -= s_c[c, 2] * s_c[c, 2] * w
            c00 = yy * zz - yz * yz
            c11 = xx * zz - xz * xz
            c22 = xx * yy - xy * xy
            det = xx * c00 - xy * (xy * zz - yz * xz) + xz * (xy * yz - yy * xz)
            if count >= 3 + clocks and det > 1e-9:
                pdop[i, t] = np.sqrt((c00 + c11 + c22) / det)
            else:
                pdop[i, t] = np.inf


def usable_and_pdop(horizon_deg: np.ndarray, group: np.ndarray, sky: SharedSky, n_clocks: int,
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(n, e) usable satellites (int16) and PDOP (float32, inf without a solution) of every point.

    ``horizon_deg`` (n, a) masks at azimuths ``0, step, ...`` (nan counts as 0 deg, as in the
    route forecast); ``group`` (n,) each point's direction group in ``sky``.
    """
    n, e = horizon_deg.shape[0], sky.offsets.shape[1] - 1
    usable = np.zeros((n, e), np.int16)
    pdop = np.full((n, e), np.inf, np.float32)
    if n and e:
        a = horizon_deg.shape[1]
        below = sky.az_index % a
        _usable_and_pdop(np.ascontiguousarray(np.nan_to_num(horizon_deg, nan=0.0), dtype=np.float64),
                         np.asarray(group, np.int64), sky.offsets, sky.unit, sky.elevation_deg, below, (below + 1) % a,
                         sky.az_frac, sky.clock, int(n_clocks), usable, pdop)
    return usable, pdop
