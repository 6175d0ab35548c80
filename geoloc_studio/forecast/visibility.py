"""Which satellites are usable behind the horizon mask, and the DOP of the usable geometry."""

from __future__ import annotations

import numpy as np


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
