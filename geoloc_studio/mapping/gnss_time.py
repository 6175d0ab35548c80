"""GNSS positions at a frame's stamp: interpolation along the fix sequence, gap flags, the
receiver's time offset, and the placement of frames on the route that coverage and the build share.

A camera frame and a GNSS epoch are never taken at the same instant: at 10 Hz a frame is up to
50 ms from the nearest fix, 0.4 m at 8 m/s. Every position used for a frame is therefore the fix
sequence interpolated (linearly, between the two fixes around it) at the frame's stamp plus the
receiver's time offset. A receiver whose stamps run late by ``offset_s`` stamps at T the position
it had at T - offset_s, so the position at frame time t is the sequence read at t + offset_s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from geoloc_studio.mapping.frames import GnssFix
from geoloc_studio.route.geometry import PLACE_MAX_LATERAL_M, PLACE_MAX_SIGMA_H_M

GOOD_SIGMA_H_M = PLACE_MAX_SIGMA_H_M  # fixes at or below this (and a fix) place frames on the route
MAX_LATERAL_M = PLACE_MAX_LATERAL_M  # ... when this close to it

# A vehicle's acceleration bound for the interpolation error of a gap g: |a| g^2 / 8 at mid-gap.
MAX_ACCEL_M_S2 = 3.0


@dataclass
class FixesAt:
    """The fix sequence read at ``n`` stamps (NaN / status -1 where it cannot be read).

    ``gap_s`` is the longer of the two intervals to the neighbouring fixes used; ``flagged`` marks
    stamps whose gap exceeds the limit (their sigma is inflated by the interpolation error bound,
    so they still count, with an honest weight); ``velocity_m_s`` is the sequence's velocity there.
    """

    xyz_m: np.ndarray  # (n, 3)
    status: np.ndarray  # (n,) the worse of the two neighbours
    sigma_h_m: np.ndarray  # (n,) the larger neighbour's, inflated by the interpolation error
    sigma_v_m: np.ndarray
    gap_s: np.ndarray
    flagged: np.ndarray  # (n,) bool
    velocity_m_s: np.ndarray  # (n, 3)

    @property
    def valid(self) -> np.ndarray:
        return np.all(np.isfinite(self.xyz_m), axis=1) & (self.status >= 0)

    def record(self, i: int) -> dict | None:
        """Stamp ``i`` as the JSON-able fix of a keyframe (None where the sequence has no position)."""
        if not self.valid[i]:
            return None
        def num(v):
            return float(v) if math.isfinite(v) else None
        return {"x_m": float(self.xyz_m[i, 0]), "y_m": float(self.xyz_m[i, 1]), "z_m": float(self.xyz_m[i, 2]),
                "status": int(self.status[i]), "sigma_h_m": num(self.sigma_h_m[i]), "sigma_v_m": num(self.sigma_v_m[i]),
                "gap_s": float(self.gap_s[i]), "gap_flagged": bool(self.flagged[i]),
                "velocity_m_s": [float(v) for v in self.velocity_m_s[i]], "interpolated": True}


def fixes_at(stamps_s: np.ndarray, fixes: Sequence[GnssFix], max_gap_s: float = 0.5, offset_s: float = 0.0) -> FixesAt:
    """The positions of ``fixes`` (those with a position: status >= 0, finite x/y/z) at ``stamps_s``
    (+ ``offset_s``), linear between the fixes either side. Stamps outside the sequence's span get
    no position; a stamp equal to a fix's stamp gets that fix."""
    t = np.asarray(stamps_s, float) + offset_s
    n = len(t)
    out = FixesAt(np.full((n, 3), np.nan), np.full(n, -1), np.full(n, np.nan), np.full(n, np.nan),
                  np.full(n, np.inf), np.zeros(n, bool), np.full((n, 3), np.nan))
    ok = [f for f in fixes if f.status >= 0 and math.isfinite(f.x_m) and math.isfinite(f.y_m) and math.isfinite(f.z_m)]
    if not ok or n == 0:
        return out
    ok.sort(key=lambda f: f.stamp_s)
    ft = np.array([f.stamp_s for f in ok])
    fp = np.array([[f.x_m, f.y_m, f.z_m] for f in ok])
    fs = np.array([f.status for f in ok])
    sh = np.array([f.sigma_h_m for f in ok], float)
    sv = np.array([f.sigma_v_m for f in ok], float)
    hi = np.searchsorted(ft, t, side="left")
    exact = (hi < len(ft)) & (ft[np.minimum(hi, len(ft) - 1)] == t)
    inside = ((hi > 0) & (hi < len(ft))) | exact
    if not inside.any():
        return out
    hi = np.clip(hi, 1, len(ft) - 1) if len(ft) > 1 else np.zeros(n, int)
    lo = np.maximum(hi - 1, 0)
    # an exact hit reads that fix alone
    lo = np.where(exact, np.minimum(np.searchsorted(ft, t, side="left"), len(ft) - 1), lo)
    hi = np.where(exact, lo, hi)
    span = ft[hi] - ft[lo]
    w = np.where(span > 0, (t - ft[lo]) / np.where(span > 0, span, 1.0), 0.0)
    pos = fp[lo] * (1 - w)[:, None] + fp[hi] * w[:, None]
    # the velocity from the fixes around the stamp (one further each side when they coincide)
    vlo, vhi = np.maximum(lo - (span == 0), 0), np.minimum(hi + (span == 0), len(ft) - 1)
    vspan = ft[vhi] - ft[vlo]
    vel = np.where(vspan[:, None] > 0, (fp[vhi] - fp[vlo]) / np.where(vspan > 0, vspan, 1.0)[:, None], np.nan)
    interp_err = MAX_ACCEL_M_S2 * span ** 2 / 8.0
    sig_h = np.sqrt(np.fmax(sh[lo], sh[hi]) ** 2 + interp_err ** 2)
    sig_v = np.sqrt(np.fmax(sv[lo], sv[hi]) ** 2 + interp_err ** 2)
    sel = np.flatnonzero(inside)
    out.xyz_m[sel] = pos[sel]
    out.status[sel] = np.minimum(fs[lo], fs[hi])[sel]
    out.sigma_h_m[sel] = sig_h[sel]
    out.sigma_v_m[sel] = sig_v[sel]
    out.gap_s[sel] = span[sel]
    out.flagged[sel] = span[sel] > max_gap_s
    out.velocity_m_s[sel] = vel[sel]
    return out


def place_frames(frame_stamps_s: np.ndarray, fix_stamps_s: np.ndarray, fix_chainage_m: np.ndarray,
                 max_fix_gap_s: float, offset_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Route chainage of each frame, interpolated in time between good fixes (given as stamps and
    their chainage; :func:`geoloc_studio.route.geometry.place_in_time` at stamp + ``offset_s``),
    and whether it is GNSS-backed (good fixes within ``max_fix_gap_s`` on both sides). Frames
    before the first or after the last good fix cannot be placed: NaN.

    The one placement the build's keyframes, the relocalisation window and ``drive coverage`` use,
    so what coverage counts is what a build can place.
    """
    from geoloc_studio.route.geometry import place_in_time

    chain, inside, backed = place_in_time(np.asarray(frame_stamps_s, float) + offset_s, fix_stamps_s, fix_chainage_m,
                                          max_fix_gap_s)
    return np.where(inside, chain, np.nan), backed & inside


def good_fix_mask(status: np.ndarray, sigma_h_m: np.ndarray, distance_to_route_m: np.ndarray,
                  good_sigma_h_m: float, max_lateral_m: float) -> np.ndarray:
    """Fixes that place a frame on the route: :func:`geoloc_studio.route.geometry.good_fixes`
    (a fix, a reported sigma at or below ``good_sigma_h_m``; unknown sigma: not good) within
    ``max_lateral_m`` of the route (farther is another street, whose projection onto the route
    would be wrong)."""
    from geoloc_studio.route.geometry import good_fixes

    return good_fixes(status, sigma_h_m, good_sigma_h_m) & (np.asarray(distance_to_route_m, float) <= max_lateral_m)


@dataclass
class OffsetEstimate:
    """The receiver time offset that best lays the map's camera centres onto the fixes."""

    offset_s: float  # best total offset (the configured one plus the correction)
    sigma_s: float  # 1-sigma from the curvature of the fit (scaled by its residual)
    identifiable: bool  # the data fix it: speed or heading vary enough over the good fixes
    rmse_at_best_m: float
    rmse_at_configured_m: float
    fixes: int

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in self.__dict__.items()}


def estimate_time_offset(centres_m: np.ndarray, fixes_m: np.ndarray, velocity_m_s: np.ndarray, sigma_m: np.ndarray,
                         configured_s: float = 0.0, search_s: float = 0.4, step_s: float = 0.005,
                         max_sigma_s: float = 0.02) -> OffsetEstimate:
    """Search the correction dt to the configured offset that minimises the weighted residual of a
    similarity from ``centres_m`` (map frame) to ``fixes_m + velocity * dt`` (the fixes read dt
    later along their sequence). A constant offset on a straight drive at constant speed is a
    shift along the street that the similarity absorbs: then the curvature is flat and the
    estimate is not identifiable; changes of speed or heading make it so."""
    from geoloc_studio.mapping.georef import umeyama

    ok = np.all(np.isfinite(centres_m), 1) & np.all(np.isfinite(fixes_m), 1) & np.all(np.isfinite(velocity_m_s), 1)
    ok &= np.isfinite(sigma_m) & (sigma_m > 0)
    n = int(ok.sum())
    if n < 8:
        return OffsetEstimate(configured_s, math.inf, False, math.nan, math.nan, n)
    c, f, v, w = centres_m[ok], fixes_m[ok], velocity_m_s[ok], 1.0 / sigma_m[ok] ** 2
    dts = np.arange(-search_s, search_s + 1e-12, step_s)
    chi2 = np.empty(len(dts))
    for i, dt in enumerate(dts):
        tgt = f + v * dt
        sim = umeyama(c, tgt, w)
        chi2[i] = float((w * ((sim.apply(c) - tgt) ** 2).sum(1)).sum())
    j = int(np.argmin(chi2))
    j0 = int(np.argmin(np.abs(dts)))
    dof = max(n * 3 - 7 - 1, 1)
    scale = chi2[j] / dof  # the map's own errors exceed the fixes' sigmas: scale the curvature
    lo, hi = max(j - 4, 0), min(j + 5, len(dts))
    a = np.polyfit(dts[lo:hi], chi2[lo:hi], 2)[0] if hi - lo >= 3 else 0.0
    sigma = math.sqrt(scale / a) if a > 0 else math.inf
    interior = 0 < j < len(dts) - 1
    rms = np.sqrt(chi2 / w.sum())  # weighted rms residual
    return OffsetEstimate(configured_s + float(dts[j]), sigma, bool(interior and sigma <= max_sigma_s),
                          float(rms[j]), float(rms[j0]), n)
