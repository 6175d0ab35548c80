"""Which satellites are usable behind the horizon mask, and the DOP of the usable geometry."""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from geoloc_studio.progress import Progress, check_cancel, report


@dataclass
class Visibility:
    """Per sample and epoch, each (n, e): usable satellites (above the cut-off and the mask, of a
    selected constellation), selected ones hidden by the mask, and the DOP of the usable ones."""

    usable: np.ndarray  # int16
    blocked: np.ndarray  # int16
    by_constellation: dict[str, np.ndarray]  # int16 (n, e) visible satellites of each constellation, selected or not
    pdop: np.ndarray  # float32, inf without a solution
    hdop: np.ndarray
    vdop: np.ndarray


def visible_and_dop(lon_deg: np.ndarray, lat_deg: np.ndarray, antenna_z_m: np.ndarray, sat_ecef_m: np.ndarray,
                    sat_constellation: np.ndarray, selected: np.ndarray, constellations: list[str],
                    horizon_deg: np.ndarray, azimuth_step_deg: float, elevation_cutoff_deg: float,
                    progress: Progress | None = None, cancel: threading.Event | None = None,
                    chunk: int = 16) -> Visibility:
    """The visibility loop of the forecast: every observer (n,) against every satellite (e, s, 3).

    ``horizon_deg`` (n, a) is the mask at azimuths ``0, azimuth_step_deg, ...`` (no nan);
    ``selected`` (s,) marks the satellites of the selected constellations; ``constellations``
    lists the ones present, each with its own receiver clock. Observers go ``chunk`` at a time
    in float32, which resolves directions to ~1e-5 deg and halves the cost.
    """
    from geoloc_studio.satellites.azel import augmented_positions, azel_from_enu, topocentric_enu_m

    n, e = len(lon_deg), sat_ecef_m.shape[0]
    usable = np.zeros((n, e), np.int16)
    blocked = np.zeros((n, e), np.int16)
    by_const = {c: np.zeros((n, e), np.int16) for c in constellations}
    pdop = np.full((n, e), np.inf, np.float32)
    hdop = np.full((n, e), np.inf, np.float32)
    vdop = np.full((n, e), np.inf, np.float32)
    clock_group = np.array([constellations.index(c) for c in sat_constellation])
    cutoff_sin = np.sin(np.radians(elevation_cutoff_deg))
    onehot = (sat_constellation[:, None] == np.array(constellations)[None, :]).astype(np.float32)
    augmented = augmented_positions(sat_ecef_m, np.float32)  # once, not per chunk
    for start in range(0, n, chunk):
        check_cancel(cancel, "forecast")
        sl = slice(start, min(n, start + chunk))
        z = np.nan_to_num(antenna_z_m[sl], nan=float(np.nanmean(antenna_z_m)))
        unit = topocentric_enu_m(lon_deg[sl], lat_deg[sl], z, sat_ecef_m, np.float32,
                                 augmented=augmented)  # (3, c, e, s)
        unit /= np.sqrt(unit[0] ** 2 + unit[1] ** 2 + unit[2] ** 2)
        above = unit[2] > cutoff_sin
        # Only satellites above the cut-off need an azimuth and a look at the mask.
        idx = np.flatnonzero(above)
        east, north, up = (unit[k].reshape(-1)[idx] for k in range(3))
        az, el = azel_from_enu(np.stack([east, north, up]))
        rows = idx // (e * unit.shape[-1]) + start
        clear = el > horizon_at_deg(horizon_deg, azimuth_step_deg, rows, az)
        ok = np.zeros(above.shape, dtype=bool)
        ok.reshape(-1)[idx[clear]] = True
        counts = ok.astype(np.float32) @ onehot  # (c, e, constellations)
        for k, c in enumerate(constellations):
            by_const[c][sl] = counts[..., k]
        use = ok & selected
        usable[sl] = use.sum(axis=-1)
        blocked[sl] = (above & ~ok & selected).sum(axis=-1)
        pdop[sl], hdop[sl], vdop[sl] = dop(unit, use, clock_group)
        report(progress, sl.stop / n, f"visibility and DOP: {sl.stop}/{n} samples")
    return Visibility(usable, blocked, by_const, pdop, hdop, vdop)


def horizon_at_deg(horizon_deg: np.ndarray, azimuth_step_deg: float, rows: np.ndarray, az_deg: np.ndarray) -> np.ndarray:
    """Mask elevation of sample ``rows[k]`` at ``az_deg[k]``, linear between azimuth steps.

    ``horizon_deg`` is (n, a) for azimuths ``0, step, ...``; nan horizons stay nan.
    """
    a = horizon_deg.shape[1]
    pos = np.mod(az_deg, 360.0) / azimuth_step_deg
    base = np.floor(pos)
    i0 = base.astype(np.int64) % a
    frac = pos - base
    h0 = horizon_deg[rows, i0]
    h1 = horizon_deg[rows, (i0 + 1) % a]
    return h0 + (h1 - h0) * frac


def fix_mask(usable: np.ndarray, pdop: np.ndarray, min_satellites: int, max_pdop: float) -> np.ndarray:
    """Where the receiver has a position fix: ``min_satellites`` or more usable and PDOP <= ``max_pdop``.

    The one rule behind the forecast's availability. ``usable`` counts and ``pdop`` share any
    shape, e.g. (n, e) or one sample's (e,); a nan or inf PDOP is no fix.
    """
    # nan and inf compare False, so an unsolvable geometry is no fix without a special case.
    return (np.asarray(usable) >= min_satellites) & (np.asarray(pdop) <= max_pdop)


def dop(enu_unit: np.ndarray, usable: np.ndarray, clock_group: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PDOP, HDOP, VDOP with one receiver clock per group (constellation); reduces the last axis.

    ``enu_unit`` (3, ..., s) unit line-of-sight vectors (east, north, up), ``usable`` (..., s)
    bool, ``clock_group`` (s,) int group of each satellite. The clocks are eliminated exactly
    (Schur complement): the position block of the inverse normal matrix is the inverse of
    ``sum_s u u^T - sum_g (sum_{s in g} u)(sum_{s in g} u)^T / n_g``. ``inf`` where the usable
    satellites are fewer than 3 + the clocks they need, or the geometry is singular.
    """
    groups, index = np.unique(np.asarray(clock_group), return_inverse=True)
    onehot = np.zeros((index.size, groups.size), dtype=np.float64)
    onehot[np.arange(index.size), index] = 1.0
    w = usable.astype(np.float64)
    u = np.asarray(enu_unit, dtype=np.float64) * w
    lead = usable.shape[:-1]
    normal = np.empty((*lead, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            normal[..., i, j] = normal[..., j, i] = np.einsum("...s,...s->...", u[i], u[j])
    n_g = w @ onehot  # (..., g)
    s_g = u @ onehot  # (3, ..., g)
    inv_n = np.where(n_g > 0, 1.0 / np.maximum(n_g, 1.0), 0.0)
    normal -= np.einsum("i...g,j...g,...g->...ij", s_g, s_g, inv_n)
    solvable = n_g.sum(axis=-1) >= 3 + (n_g > 0).sum(axis=-1)
    solvable &= np.linalg.det(normal) > 1e-9
    normal[~solvable] = np.eye(3)
    cov = np.linalg.inv(normal)
    var = np.stack([cov[..., 0, 0], cov[..., 1, 1], cov[..., 2, 2]])
    var[:, ~solvable] = np.inf
    return np.sqrt(var.sum(axis=0)), np.sqrt(var[0] + var[1]), np.sqrt(var[2])
