"""Georeferencing: a robust, weighted similarity from the SfM frame to the project CRS.

Targets are the GNSS fixes attached to the keyframes. Each fix is weighted by its status
(RTK > SBAS > plain) and covariance; fixes without a fix or with a large reported sigma are
not used at all (inside an urban canyon they are the bad ones and must not pull the map).
A weighted RANSAC over three-fix samples rejects the remaining multipath outliers, then a
weighted Umeyama fit with Huber reweighting refines on the inliers.

On a nearly straight drive the camera centres leave the roll about the trajectory axis
undetermined; a level-camera prior (the mean camera "down" axis, seen across the trajectory,
points down) then fixes it. The fit fails with a ``GeorefError`` when the good fixes are too
few or too clustered along the segment to fix scale and heading.

One similarity cannot undo the drift of monocular SfM over a long canyon (on the sample's
610 m seg-001: 4.7 m in the middle, from ~0.5 deg of heading drift and ~0.6 % of scale drift,
with the fixes only at the ends). :func:`refine_along_route` then bends the trajectory
smoothly (a correction field along the drive, knots every ``knot_m``) so that it keeps to the
GNSS fixes, keeps a constant lateral offset from the route where the route is straight (a
vehicle keeps its lane: ``route_lateral_sigma_m``) and a constant height above the DTM (it
drives on the ground: ``ground_sigma_m``); points and camera yaw follow the field. The lane
offset and the camera height are estimated, not assumed. This assumes the route is drawn
along the road (a centreline or any line parallel to it): disable it with
``route_lateral_sigma_m = 0`` where it is not.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from geoloc_studio.errors import GeolocError
from geoloc_studio.fsutil import atomic_write_bytes, atomic_write_text
from geoloc_studio.mapping.stages import mark_done, read_marker
from geoloc_studio.route.geometry import project_onto_route

if TYPE_CHECKING:
    from geoloc_studio.drives.odometry import OdometryTrack
    from geoloc_studio.terrain.walls import WallField

STAGE = "georef"
STATUS_WEIGHT = {0: 0.25, 1: 0.5, 2: 1.0}


class GeorefError(GeolocError):
    """The GNSS fixes cannot fix the map's scale, heading or position."""


@dataclass(frozen=True)
class GeorefConfig:
    max_sigma_h_m: float = 0.5  # fixes reporting more than this are ignored
    sigma_floor_m: float = 0.02  # keeps one over-confident fix from dominating
    min_fixes: int = 6
    min_span_m: float = 15.0  # good fixes must spread this far along the segment ...
    min_span_fraction: float = 0.3  # ... and over this share of its keyframe chainage
    ransac_iterations: int = 500
    ransac_threshold_m: float = 0.5
    huber_m: float = 0.15
    straight_ratio: float = 0.05  # lateral/along spread below this: roll from the level prior
    seed: int = 0
    antenna_above_camera_m: float = 0.0  # GNSS antenna height above the camera centre (lever arm)
    gnss_time_offset_s: float = 0.0  # the one the keyframes' fixes were read with (reported against the estimate)
    # refine_along_route (0 disables a term; both 0: the similarity alone)
    route_lateral_sigma_m: float = 0.3
    ground_sigma_m: float = 0.15
    knot_m: float = 20.0
    smooth_sigma_m: float = 0.05  # second difference of the correction between knots
    straight_window_m: float = 15.0  # route straight within +- this (heading change below ...)
    straight_max_turn_deg: float = 3.0
    min_refine_length_m: float = 80.0  # shorter maps keep the similarity alone
    # the refinement also keeps to the fixes the similarity did not use (float, multipath), each
    # weighted by its reported sigma: measured in docs/mapping.md (a long canyon)
    refine_with_float_fixes: bool = False
    # facade points against the DSM's walls (wall_shift_sigma_m = 0 disables): see _wall_shift_rows
    wall_shift_sigma_m: float = 0.15  # one window's shift observation
    wall_window_m: float = 20.0
    wall_capture_m: float = 3.0  # the first iteration's search reach; it shrinks to wall_min_capture_m
    wall_min_capture_m: float = 0.8
    wall_min_contrast: float = 1.25  # shifts the walls do not decide clearly are not used
    wall_min_height_m: float = 2.5  # above the ground: below this, cars and kerbs, not walls
    wall_max_range_m: float = 30.0  # from the keyframe the point follows (far points are noisy)
    wall_points_per_keyframe: int = 400
    wall_iterations: int = 10
    # uncertainty: fixes at or below this sigma fix the along-track position; keyframes farther
    # than along_reach_m of travel from one (or from a wall window that decided the along shift)
    # rest on SfM alone along the route
    along_fix_sigma_m: float = 0.3
    along_reach_m: float = 10.0
    sfm_drift_per_m: float = 0.02  # 1-sigma along-track drift of SfM per metre from what fixes it (docs/mapping.md)
    # wheel odometry (the drive's nav_msgs/Odometry or TwistStamped; [mapping] use_odometry,
    # --no-odometry): the distance travelled between keyframes ~odometry_window_m apart is an
    # observation of the refinement, the odometry's scale error (tyre radius) an unknown of it
    use_odometry: bool = True
    odometry_window_m: float = 2.5
    odometry_sigma_rel: float = 0.002  # slip and tyre deformation beyond the constant scale error
    odometry_keyframe_sigma_m: float = 0.02  # a keyframe centre's own scatter along the drive (SfM)
    odometry_knot_m: float = 10.0  # with odometry: knots this close (at most knot_m) ...
    odometry_smooth_sigma_m: float = 0.5  # ... and the correction's second difference along the route this loose
    # After the refinement, a bundle adjustment of the SfM model with every keyframe's refined centre
    # as a prior weighted by its claimed sigma (floored), points free: the points are triangulated
    # again with the corrected cameras instead of being carried by their nearest keyframe, which
    # cannot undo a model that drifted anisotropically (docs/mapping.md, the 245 m canyon)
    final_bundle_adjustment: bool = True
    final_ba_sigma_floor_m: float = 0.02
    final_ba_max_iterations: int = 10  # it starts from the refined solve: 50 gave the same accuracy in 10x the time
    # a Cauchy loss (1 px) on the reprojection errors: the carried points start up to metres off, and
    # a plain loss let a few bad tracks bend the open squares (160 m canyon: QA 52/59 plain, 55/59 robust)
    final_ba_robust_reprojection: bool = True


@dataclass
class Similarity:
    """x_world = scale * rotation @ x_model + translation."""

    scale: float
    rotation: np.ndarray
    translation_m: np.ndarray

    def apply(self, x: np.ndarray) -> np.ndarray:
        return self.scale * np.asarray(x, float) @ self.rotation.T + self.translation_m

    def to_dict(self) -> dict:
        return {"scale": self.scale, "rotation": self.rotation.tolist(), "translation_m": self.translation_m.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> Similarity:
        return cls(float(d["scale"]), np.asarray(d["rotation"], float), np.asarray(d["translation_m"], float))


@dataclass
class GeorefResult:
    sim: Similarity
    residual_m: np.ndarray  # per keyframe with a used fix, 3D
    residual_h_m: np.ndarray
    used: np.ndarray  # bool per keyframe: fix good enough to be considered
    inlier: np.ndarray  # bool per keyframe: RANSAC inlier
    rmse_m: float
    rmse_h_m: float
    roll_prior_applied: bool
    roll_correction_deg: float
    level_error_deg: float  # mean camera down vs gravity, across the trajectory axis
    straightness: float
    extra: dict = field(default_factory=dict)

    def summary(self) -> dict:
        return {
            "scale": self.sim.scale,
            "fixes_used": int(self.used.sum()),
            "inliers": int(self.inlier.sum()),
            "rmse_m": self.rmse_m,
            "rmse_h_m": self.rmse_h_m,
            "max_residual_m": float(np.max(self.residual_m[self.inlier])) if self.inlier.any() else math.nan,
            "roll_prior_applied": self.roll_prior_applied,
            "roll_correction_deg": self.roll_correction_deg,
            "level_error_deg": self.level_error_deg,
            "straightness": self.straightness,
            **self.extra,
        }


def umeyama(src: np.ndarray, dst: np.ndarray, w: np.ndarray | None = None) -> Similarity:
    """Weighted least-squares similarity dst ~ s R src + t (Umeyama 1991)."""
    w = np.ones(len(src)) if w is None else np.asarray(w, float)
    w = w / w.sum()
    mu_s, mu_d = w @ src, w @ dst
    a, b = src - mu_s, dst - mu_d
    cov = (b * w[:, None]).T @ a
    u, d, vt = np.linalg.svd(cov)
    s_fix = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s_fix[2, 2] = -1
    rot = u @ s_fix @ vt
    var_s = float(w @ (a**2).sum(1))
    scale = float(np.trace(np.diag(d) @ s_fix) / var_s) if var_s > 0 else 1.0
    return Similarity(scale, rot, mu_d - scale * rot @ mu_s)


def fix_weights(status: np.ndarray, sigma_h_m: np.ndarray, config: GeorefConfig) -> np.ndarray:
    """Per-fix weight; 0 for fixes not to be used (no fix, unknown or large sigma)."""
    status = np.asarray(status)
    sig = np.asarray(sigma_h_m, float)
    ok = (status >= 0) & np.isfinite(sig) & (sig <= config.max_sigma_h_m)
    sw = np.array([STATUS_WEIGHT.get(int(s), 1.0) if s >= 0 else 0.0 for s in status])
    w = np.where(ok, sw / (np.maximum(sig, config.sigma_floor_m) ** 2 + 1e-12), 0.0)
    return w


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def _level_roll(axis: np.ndarray, down_world: np.ndarray) -> float:
    """Angle about ``axis`` that turns the mean camera down vector, seen across the axis,
    onto gravity (-z) seen across the axis."""
    a = axis / np.linalg.norm(axis)
    g = np.array([0.0, 0.0, -1.0])
    d_p = down_world - a * (a @ down_world)
    g_p = g - a * (a @ g)
    if np.linalg.norm(d_p) < 1e-9 or np.linalg.norm(g_p) < 1e-9:
        return 0.0
    d_p, g_p = d_p / np.linalg.norm(d_p), g_p / np.linalg.norm(g_p)
    return math.atan2(a @ np.cross(d_p, g_p), d_p @ g_p)


def estimate_georef(
    centres_model: np.ndarray,
    world_from_cam_rot_model: np.ndarray,
    fixes_m: np.ndarray,
    status: np.ndarray,
    sigma_h_m: np.ndarray,
    chainage_m: np.ndarray,
    config: GeorefConfig = GeorefConfig(),
    what: str = "georeferencing",
) -> GeorefResult:
    """Fit the similarity from SfM camera centres to their GNSS fixes.

    ``centres_model`` (k,3) and ``world_from_cam_rot_model`` (k,3,3) come from SfM; ``fixes_m``
    (k,3) are fix positions in the project CRS (NaN rows: no fix); ``status``/``sigma_h_m``
    describe each fix; ``chainage_m`` (k,) places every keyframe along the route.
    """
    c = np.asarray(centres_model, float)
    f = np.asarray(fixes_m, float) - np.array([0.0, 0.0, config.antenna_above_camera_m])
    has = np.all(np.isfinite(f), axis=1)
    w = np.where(has, fix_weights(np.where(has, status, -1), np.where(has, sigma_h_m, np.nan), config), 0.0)
    used = w > 0
    n = int(used.sum())
    chain = np.asarray(chainage_m, float)
    span_all = float(np.ptp(chain)) if len(chain) else 0.0
    span_good = float(np.ptp(chain[used])) if n else 0.0
    need = max(config.min_span_m, config.min_span_fraction * span_all)
    rule = (f"need >= {config.min_fixes} good fixes (status >= 0, sigma_h <= {config.max_sigma_h_m} m) "
            f"spread over >= {need:.0f} m of the segment")
    if n < config.min_fixes:
        raise GeorefError(f"{what}: only {n} good GNSS fixes among {len(c)} keyframes; {rule}")
    if span_good < need:
        raise GeorefError(
            f"{what}: the {n} good GNSS fixes are clustered within {span_good:.1f} m of the "
            f"{span_all:.0f} m mapped; they cannot fix scale and heading; {rule}")
    idx = np.flatnonzero(used)
    rng = np.random.default_rng(config.seed)
    p = w[idx] / w[idx].sum()
    sig = np.maximum(np.where(used, sigma_h_m, np.inf), config.sigma_floor_m)
    thresh = np.maximum(config.ransac_threshold_m, 3 * sig)
    best_score, best_inl = -1.0, used.copy()
    for _ in range(config.ransac_iterations):
        pick = rng.choice(idx, 3, replace=False, p=p)
        sim = umeyama(c[pick], f[pick])
        if not (np.isfinite(sim.scale) and sim.scale > 0):
            continue
        r = np.linalg.norm(sim.apply(c[idx]) - f[idx], axis=1)
        inl = r < thresh[idx]
        score = float(w[idx][inl].sum())
        if score > best_score:
            best_score = score
            best_inl = np.zeros(len(c), bool)
            best_inl[idx[inl]] = True
    inl_idx = np.flatnonzero(best_inl)
    if len(inl_idx) < config.min_fixes or np.ptp(chain[inl_idx]) < need:
        raise GeorefError(
            f"{what}: only {len(inl_idx)} of {n} good GNSS fixes agree with one similarity "
            f"(within {config.ransac_threshold_m} m); {rule}")
    # Huber IRLS on the inliers: robust to the few borderline fixes.
    iw = w[inl_idx].copy()
    for _ in range(10):
        sim = umeyama(c[inl_idx], f[inl_idx], iw)
        r = np.linalg.norm(sim.apply(c[inl_idx]) - f[inl_idx], axis=1)
        iw = w[inl_idx] * np.minimum(1.0, config.huber_m / np.maximum(r, 1e-9))
    # Roll about the trajectory axis: from centres if they spread sideways, else level prior.
    tw = w[inl_idx] / w[inl_idx].sum()
    centred = f[inl_idx] - tw @ f[inl_idx]
    _, sv, vt = np.linalg.svd(centred * np.sqrt(tw)[:, None], full_matrices=False)
    straightness = float(sv[1] / sv[0]) if sv[0] > 0 else 0.0
    axis = vt[0]
    down_world = (sim.rotation @ np.asarray(world_from_cam_rot_model)[:, :, 1].T).T.mean(0)
    roll = _level_roll(axis, down_world)
    applied = straightness < config.straight_ratio
    if applied:
        rot_fix = _axis_rotation(axis, roll)
        centre = tw @ f[inl_idx]
        sim = Similarity(sim.scale, rot_fix @ sim.rotation, rot_fix @ (sim.translation_m - centre) + centre)
        down_world = rot_fix @ down_world
    level_error = abs(math.degrees(_level_roll(axis, down_world)))
    res = np.full(len(c), np.nan)
    res_h = np.full(len(c), np.nan)
    d = sim.apply(c[idx]) - f[idx]
    res[idx] = np.linalg.norm(d, axis=1)
    res_h[idx] = np.linalg.norm(d[:, :2], axis=1)
    return GeorefResult(
        sim=sim,
        residual_m=res,
        residual_h_m=res_h,
        used=used,
        inlier=best_inl,
        rmse_m=float(np.sqrt(np.mean(res[inl_idx] ** 2))),
        rmse_h_m=float(np.sqrt(np.mean(res_h[inl_idx] ** 2))),
        roll_prior_applied=bool(applied),
        roll_correction_deg=math.degrees(roll) if applied else 0.0,
        level_error_deg=level_error,
        straightness=straightness,
        extra={"good_span_m": span_good, "mapped_span_m": span_all},
    )


def _hat_basis(a: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """Linear B-spline (hat) weights of positions ``a`` on ``knots``: (len(a), len(knots))."""
    j = np.clip(np.searchsorted(knots, a, side="right") - 1, 0, len(knots) - 2)
    w = np.clip((a - knots[j]) / (knots[j + 1] - knots[j]), 0.0, 1.0)
    B = np.zeros((len(a), len(knots)))
    B[np.arange(len(a)), j] = 1.0 - w
    B[np.arange(len(a)), j + 1] = w
    return B


def straight_route_mask(chainage_m: np.ndarray, route_xy_m: np.ndarray, route_chainage_m: np.ndarray,
                        window_m: float, max_turn_deg: float) -> np.ndarray:
    """True where the route's heading changes less than ``max_turn_deg`` within +- ``window_m``."""
    d = np.diff(route_xy_m, axis=0)
    head = np.unwrap(np.arctan2(d[:, 0], d[:, 1]))
    mid = 0.5 * (route_chainage_m[1:] + route_chainage_m[:-1])
    lo = np.interp(chainage_m - window_m, mid, head)
    hi = np.interp(chainage_m + window_m, mid, head)
    here = np.interp(chainage_m, mid, head)
    turn = np.maximum(np.abs(hi - here), np.abs(here - lo))
    # a polyline vertex inside the window is a turn however small the interpolated change
    for c in route_chainage_m[1:-1][np.abs(np.diff(head)) > math.radians(max_turn_deg)]:
        turn[np.abs(chainage_m - c) <= window_m] = math.inf
    return np.degrees(turn) < max_turn_deg


def refine_along_route(
    world_m: np.ndarray,
    fixes_m: np.ndarray,
    fix_sigma_m: np.ndarray,
    route_xy_m: np.ndarray | None,
    route_chainage_m: np.ndarray | None,
    ground_m=None,
    config: GeorefConfig = GeorefConfig(),
    iterations: int = 4,
    walls: WallTerm | None = None,
    odometry: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    prior_fixes: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, dict]:
    """Smooth correction (k, 3) of camera centres ``world_m`` (time order, after the similarity).

    ``fixes_m`` (k, 3) are the fixes to keep to (NaN rows: none) with per-axis sigmas
    ``fix_sigma_m`` (k, 3); ``ground_m(x, y)`` gives the ground height (None: no ground term).
    Solves a linear least-squares problem for the correction at knots every ``knot_m`` of
    travel, a lane offset and a camera height, re-linearising the route projection; lateral
    residuals get Huber weights (lane changes, a swerve round a parked car). With ``walls``,
    every iteration adds the along- and across-track shifts that lay each window's facade
    points onto the DSM's walls (:func:`_wall_shift_rows`; each point follows its keyframe's
    correction and yaw change), searched within a reach that shrinks every iteration. With
    ``odometry`` ((k,) distance travelled, its variance and its piece at each keyframe: see
    :meth:`~geoloc_studio.drives.odometry.OdometryTrack.at`), the distance between keyframes
    ``odometry_window_m`` apart is observed (:func:`_odometry_rows`) and the odometry's scale
    error is a further unknown. ``prior_fixes`` ((k, 3) positions, NaN: none, and their (k, 3)
    sigmas) are the fixes SfM's bundle adjustment already took as pose priors: the model holds
    their information, so they enter the covariance of the correction (not the solve again).
    Returns the correction and a summary.
    """
    w = np.asarray(world_m, float)
    k = len(w)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(w[:, :2], axis=0), axis=1))])
    pairs = _odometry_pairs(arc, odometry, config.odometry_window_m) if odometry is not None else np.zeros((0, 2), int)
    # measured distances say where along the street every keyframe is: the correction may bend
    # along the route as much as they ask (monocular drift of metres over 200 m is not smooth at
    # 20 m), while across it and up the lane and the ground keep it smooth as before
    knot_m = min(config.knot_m, config.odometry_knot_m) if len(pairs) else config.knot_m
    smooth_along_m = config.odometry_smooth_sigma_m if len(pairs) else config.smooth_sigma_m
    # across as stiff as before (a second difference over knots half as far apart is a curvature
    # four times larger for the same sigma: measured, 10 m knots at 5 cm let the lane term's noise
    # in, 0.024 -> 0.036 m across on the 160 m canyon); up keeps 5 cm per knot (the ground holds it)
    smooth_across_m = config.smooth_sigma_m * (knot_m / config.knot_m) ** 2
    n_knots = max(2, int(math.ceil(arc[-1] / knot_m)) + 1)
    knots = np.linspace(0.0, arc[-1], n_knots)
    B = _hat_basis(arc, knots)
    nk = n_knots
    n_unk = 3 * nk + 3  # corrections (x, y, z at each knot), lane offset, camera height, odometry scale error
    use_route = route_xy_m is not None and config.route_lateral_sigma_m > 0
    use_ground = ground_m is not None and config.ground_sigma_m > 0
    has_fix = np.all(np.isfinite(fixes_m), axis=1)
    straight = np.zeros(k, bool)
    if use_route:
        chain = project_onto_route(w[:, :2], route_xy_m, route_chainage_m).chainage_m
        straight = straight_route_mask(chain, route_xy_m, route_chainage_m, config.straight_window_m,
                                       config.straight_max_turn_deg)
    g0 = ground_m(w[:, 0], w[:, 1]) if use_ground else np.full(k, np.nan)
    ground_ok = np.isfinite(g0)
    lat_w = np.ones(k)
    delta = np.zeros((k, 3))
    lane = height = math.nan
    use_walls = walls is not None and config.wall_shift_sigma_m > 0 and len(walls.points_m) > 0
    if use_walls:
        iterations = max(iterations, config.wall_iterations)
    wall_stats: dict = {}
    wall_along = np.zeros(k, bool)
    tk = np.gradient(np.stack([np.interp(knots, arc, w[:, 0]), np.interp(knots, arc, w[:, 1])], 1), axis=0)
    tk /= np.maximum(np.linalg.norm(tk, axis=1), 1e-12)[:, None]  # the direction of travel at each knot
    for it in range(iterations):
        p = w + delta
        rows, rhs = [], []
        if len(pairs):
            A, b = _odometry_rows(p, delta, B, nk, n_unk, odometry, pairs, config)
            rows.append(A)
            rhs.append(b)
        if use_walls:
            reach = max(config.wall_min_capture_m, config.wall_capture_m * 0.75 ** it)
            A, b, wall_stats, wall_along = _wall_shift_rows(walls, w, p, B, arc, nk, n_unk, reach, config)
            rows.append(A)
            rhs.append(b)
        for axis in range(3):  # GNSS
            sel = np.flatnonzero(has_fix)
            A = np.zeros((len(sel), n_unk))
            A[:, axis * nk:(axis + 1) * nk] = B[sel]
            sig = fix_sigma_m[sel, axis]
            rows.append(A / sig[:, None])
            rhs.append((fixes_m[sel, axis] - w[sel, axis]) / sig)
        if use_route and straight.any():
            on_route = project_onto_route(p[:, :2], route_xy_m)
            off, normal = on_route.lateral_m, on_route.normal_xy
            sel = np.flatnonzero(straight)
            # offset(p) ~ offset(w + delta_now) + n . (delta - delta_now); residual offset - lane
            A = np.zeros((len(sel), n_unk))
            A[:, 0:nk] = B[sel] * normal[sel, 0:1]
            A[:, nk:2 * nk] = B[sel] * normal[sel, 1:2]
            A[:, 3 * nk] = -1.0
            base = off[sel] - (normal[sel] * delta[sel, :2]).sum(1)
            wt = np.sqrt(lat_w[sel]) / config.route_lateral_sigma_m
            rows.append(A * wt[:, None])
            rhs.append(-base * wt)
        if use_ground and ground_ok.any():
            gz = ground_m(p[:, 0], p[:, 1])
            sel = np.flatnonzero(np.isfinite(gz))
            A = np.zeros((len(sel), n_unk))
            A[:, 2 * nk:3 * nk] = B[sel]
            A[:, 3 * nk + 1] = -1.0
            rows.append(A / config.ground_sigma_m)
            rhs.append((gz[sel] - w[sel, 2]) / config.ground_sigma_m)
        # smoothness: second differences of the correction, horizontally along and across the
        # direction of travel at the middle knot (with one sigma for both, the same as per axis)
        for name in ("along", "across", "up"):
            D = np.zeros((nk - 2, n_unk))
            for j in range(nk - 2):
                u = tk[j + 1] if name == "along" else np.array([tk[j + 1, 1], -tk[j + 1, 0]])
                for axis in ((0, 1) if name != "up" else (2,)):
                    D[j, axis * nk + j:axis * nk + j + 3] = np.array([1.0, -2.0, 1.0]) * (u[axis] if name != "up" else 1.0)
            rows.append(D / {"along": smooth_along_m, "across": smooth_across_m, "up": config.smooth_sigma_m}[name])
            rhs.append(np.zeros(nk - 2))
        # weak priors keep the lane offset / height / scale error defined when their terms are absent
        P = np.zeros((3, n_unk))
        P[0, 3 * nk] = P[1, 3 * nk + 1] = P[2, 3 * nk + 2] = 1e-3
        rows.append(P)
        rhs.append(np.zeros(3))
        A_all, b_all = np.vstack(rows), np.concatenate(rhs)
        x, *_ = np.linalg.lstsq(A_all, b_all, rcond=None)
        delta = np.stack([B @ x[a * nk:(a + 1) * nk] for a in range(3)], 1)
        lane, height = float(x[3 * nk]), float(x[3 * nk + 1])
        if use_route and straight.any():
            off = project_onto_route((w + delta)[:, :2], route_xy_m).lateral_m
            r = np.abs(off - lane)
            h = 2.0 * config.route_lateral_sigma_m
            lat_w = np.where(r <= h, 1.0, h / np.maximum(r, 1e-9))
    p = w + delta
    info = {"knots": int(nk), "correction_max_m": float(np.linalg.norm(delta, axis=1).max()),
            "correction_rms_m": float(np.sqrt(np.mean((delta ** 2).sum(1)))), "knot_m": float(knots[1] - knots[0]),
            "route_constrained_keyframes": int(straight.sum()) if use_route else 0,
            "ground_constrained_keyframes": int(ground_ok.sum()) if use_ground else 0}
    if use_route and straight.any():
        off = project_onto_route(p[:, :2], route_xy_m).lateral_m
        info["lane_offset_m"] = lane
        info["lateral_rmse_m"] = float(np.sqrt(np.mean((off[straight] - lane) ** 2)))
    if use_walls:
        info.update(wall_stats)
    if use_ground and ground_ok.any():
        gz = ground_m(p[:, 0], p[:, 1])
        ok = np.isfinite(gz)
        info["camera_height_m"] = height
        info["height_rmse_m"] = float(np.sqrt(np.mean((p[ok, 2] - gz[ok] - height) ** 2)))
    extra = None
    if prior_fixes is not None:  # what the priors told the model: rows of the covariance only
        pf, ps = prior_fixes
        sel = np.flatnonzero(np.all(np.isfinite(pf), axis=1) & ~has_fix & np.all(np.isfinite(ps) & (ps > 0), axis=1))
        extra = np.zeros((3 * len(sel), n_unk))
        for axis in range(3):
            extra[axis * len(sel):(axis + 1) * len(sel), axis * nk:(axis + 1) * nk] = B[sel] / ps[sel, axis:axis + 1]
        info["prior_fixes_in_covariance"] = int(len(sel))
    cov, info["variance_factor"], C = _solve_covariance(A_all, b_all, x, B, nk, extra)
    # what fixes the position along the route: good fixes (RTK-grade sigma), decided wall windows,
    # and, between them, the distance the odometry measured
    sig_h = np.where(has_fix, fix_sigma_m[:, 0], np.inf)
    by_odometry = np.zeros(k, bool)
    if len(pairs):
        for a, b in pairs:
            by_odometry[a:b + 1] = True
        c = p[pairs[:, 1]] - p[pairs[:, 0]]
        d = odometry[0][pairs[:, 1]] - odometry[0][pairs[:, 0]]
        e = float(x[3 * nk + 2])
        info["odometry"] = {"observations": int(len(pairs)), "window_m": config.odometry_window_m,
                            "scale_error": e, "scale_error_sigma": float(math.sqrt(max(C[3 * nk + 2, 3 * nk + 2], 0.0))),
                            "residual_rms_m": float(np.sqrt(np.mean((d / (1 + e) - np.linalg.norm(c, axis=1)) ** 2))),
                            "keyframes_covered": int(by_odometry.sum())}
    info["keyframe_cov_m2"] = cov
    info["along_observed"] = {"gnss": sig_h <= config.along_fix_sigma_m, "walls": wall_along, "odometry": by_odometry}
    return delta, info


def _odometry_pairs(arc: np.ndarray, odometry: tuple[np.ndarray, np.ndarray, np.ndarray], window_m: float) -> np.ndarray:
    """(m, 2) keyframe index pairs (time order), each ~``window_m`` of travel apart and in one piece of
    the odometry track, chained (each pair starts where the previous ended)."""
    travel, _var, piece = odometry
    pairs, a = [], None
    for i in range(len(arc)):
        if not np.isfinite(travel[i]):
            a = None
        elif a is None or piece[i] != piece[a]:
            a = i
        elif arc[i] - arc[a] >= window_m:
            if travel[i] - travel[a] > 0.1 * window_m:  # the vehicle moved (a stop gives no distance to compare)
                pairs.append((a, i))
            a = i
    return np.asarray(pairs, int).reshape(-1, 2)


def _odometry_rows(p: np.ndarray, delta: np.ndarray, B: np.ndarray, nk: int, n_unk: int,
                   odometry: tuple[np.ndarray, np.ndarray, np.ndarray], pairs: np.ndarray,
                   config: GeorefConfig) -> tuple[np.ndarray, np.ndarray]:
    """Whitened rows: the distance d the odometry measured between each pair of keyframes is
    (1 + scale error) x their distance along the corrected trajectory (the chord, linearised at the
    current trajectory ``p``): u . (delta_b - delta_a) + e d = d - |p_b - p_a| + u . (current).

    Errors: the odometry's own (``odometry_sigma_rel`` of d, plus the reported speed variances
    integrated) and each keyframe centre's scatter (``odometry_keyframe_sigma_m``), which pairs that
    share a keyframe share, with opposite signs: the covariance is tridiagonal, whitened by its
    Cholesky factor so that a chain of pairs weighs what the drive's length does, not more."""
    from scipy.linalg import cholesky, solve_triangular

    travel, var, _piece = odometry
    a, b = pairs[:, 0], pairs[:, 1]
    c = p[b] - p[a]
    length = np.linalg.norm(c, axis=1)
    u = c / np.maximum(length, 1e-9)[:, None]
    d = travel[b] - travel[a]
    A = np.zeros((len(pairs), n_unk))
    for axis in range(3):
        A[:, axis * nk:(axis + 1) * nk] = u[:, axis:axis + 1] * (B[b] - B[a])
    A[:, 3 * nk + 2] = d
    rhs = d - length + ((delta[b] - delta[a]) * u).sum(1)
    s2 = config.odometry_keyframe_sigma_m ** 2
    cov = np.diag((config.odometry_sigma_rel * d) ** 2 + np.maximum(var[b] - var[a], 0.0) + 2 * s2)
    shared = a[1:] == b[:-1]
    idx = np.flatnonzero(shared)
    cov[idx, idx + 1] = cov[idx + 1, idx] = -s2
    L = cholesky(cov, lower=True)
    return solve_triangular(L, A, lower=True), solve_triangular(L, rhs, lower=True)


def _solve_covariance(A: np.ndarray, b: np.ndarray, x: np.ndarray, B: np.ndarray, nk: int,
                      extra: np.ndarray | None = None) -> tuple[np.ndarray, float, np.ndarray]:
    """Per-keyframe 3x3 covariance (m^2) of the correction from the normal equations of the
    (whitened) solve, scaled by the a posteriori variance factor when the residuals exceed the
    stated sigmas (never below: the sigmas are what the inputs claim); the factor; and the
    (scaled) covariance of every unknown. ``extra`` (whitened rows) is information the solve did
    not take but the trajectory holds; it adds to the normal matrix, not to the factor."""
    N = A.T @ A if extra is None else A.T @ A + extra.T @ extra
    C = np.linalg.pinv(N)
    r = A @ x - b
    factor = max(1.0, float(r @ r) / max(len(b) - len(x), 1))
    cov = np.zeros((len(B), 3, 3))
    for a in range(3):
        for c in range(3):
            cov[:, a, c] = np.einsum("kj,jl,kl->k", B, C[a * nk:(a + 1) * nk, c * nk:(c + 1) * nk], B) * factor
    return cov, factor, C * factor


@dataclass
class WallTerm:
    """Facade points for :func:`refine_along_route`: positions after the similarity, the
    (time-ordered) keyframe each one follows, and its height level in ``field``."""

    field: WallField
    points_m: np.ndarray  # (n, 3)
    near: np.ndarray  # (n,) int
    level: np.ndarray  # (n,) int


def local_scale(before: np.ndarray, after: np.ndarray, window_m: float = 10.0) -> np.ndarray:
    """Per keyframe, how much trajectory ``before`` is stretched into ``after`` (both (k, 3),
    time order) over +- ``window_m`` of travel: the length ratio of that stretch of the drive."""
    def arc(t):
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(t[:, :2], axis=0), axis=1))])
    a0, a1 = arc(before), arc(after)
    lo = np.interp(a0 - window_m, a0, a1)
    hi = np.interp(a0 + window_m, a0, a1)
    span = np.interp(a0 + window_m, a0, a0) - np.interp(a0 - window_m, a0, a0)
    return np.where(span > 0, (hi - lo) / np.maximum(span, 1e-9), 1.0)


def moved_points(points_m: np.ndarray, near: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Points carried by the keyframe each follows when the trajectory ``before`` becomes
    ``after`` (both (k, 3), time order): its shift, turned with its yaw change and scaled with
    the local stretch of the drive. Monocular drift is a drift of scale, and it scales the street
    as much as the stretch of road along it: a map whose trajectory were made right but whose
    street stayed 2 % too wide would put a camera that sees it 20 m ahead 0.4 m off along it."""
    yaw = _yaw_rotations(before, after)
    scale = local_scale(before, after)
    rel = (points_m - before[near]) * scale[near][:, None]
    return after[near] + np.einsum("nij,nj->ni", yaw[near], rel)


def _best_shift(field: WallField, q: np.ndarray, level: np.ndarray, u: np.ndarray, reach_m: float,
                step_m: float = 0.1, tau_m: float = 1.0) -> tuple[float, float]:
    """The shift along unit vector ``u`` (within +- ``reach_m``) that lays points ``q`` best onto
    the walls (mean squared wall distance, truncated at ``tau_m``), and its contrast: the lowest
    cost at least 0.7 m away over the best cost (1: the walls do not decide the shift). The
    search is exhaustive, so it cannot be caught in the wrong corner the way ICP can."""
    shifts = np.arange(-reach_m, reach_m + 1e-9, step_m)
    qs = q[:, None, :2] + shifts[None, :, None] * u[None, None, :]
    d, _ = field.sample(qs[..., 0].ravel(), qs[..., 1].ravel(), np.repeat(level, len(shifts)))
    r = np.minimum(np.abs(np.nan_to_num(d.reshape(len(q), len(shifts)), nan=tau_m)), tau_m)
    cost = np.mean(r ** 2, axis=0)
    i = int(np.argmin(cost))
    if i == 0 or i == len(shifts) - 1:
        return 0.0, 1.0
    contrast = float(cost[np.abs(shifts - shifts[i]) >= 0.7].min() / max(cost[i], 1e-9))
    a, b, c = cost[i - 1], cost[i], cost[i + 1]
    sub = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) > 0 else 0.0
    return float(shifts[i] + step_m * np.clip(sub, -0.5, 0.5)), contrast


def _wall_shift_rows(walls: WallTerm, w: np.ndarray, p: np.ndarray, B: np.ndarray, arc: np.ndarray, nk: int,
                     n_unk: int, reach_m: float, config: GeorefConfig) -> tuple[np.ndarray, np.ndarray, dict]:
    """Wall observations at the current trajectory ``p``: for each window of the drive, the
    shift of its facade points along the direction of travel, then across it, that lays them
    onto the DSM's walls, kept where the walls decide it (side streets and steps in the roof
    line decide the along-track shift; the facades lining the street the across-track one)."""
    q = moved_points(walls.points_m, walls.near, w, p)
    half = 0.5 * config.wall_window_m
    tangent = np.gradient(p[:, :2], axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1), 1e-12)[:, None]
    rows, rhs = [], []
    found = {"along": [], "across": []}
    along_kf = np.zeros(len(w), bool)
    for centre in np.arange(0.0, arc[-1] + 1e-9, half):
        ks = np.flatnonzero(np.abs(arc - centre) <= half)
        sel = np.flatnonzero((walls.near >= ks[0]) & (walls.near <= ks[-1])) if len(ks) >= 3 else []
        if len(sel) < 50:
            continue
        t = tangent[ks].mean(0)
        t /= np.linalg.norm(t)
        offset = np.zeros(2)
        for name, u in (("along", t), ("across", np.array([t[1], -t[0]]))):
            s_m, contrast = _best_shift(walls.field, q[sel] + np.append(offset, 0.0), walls.level[sel], u, reach_m)
            if contrast < config.wall_min_contrast:
                continue
            offset = offset + s_m * u
            found[name].append(s_m)
            if name == "along":
                along_kf[ks] = True
            # the window's keyframes move by s_m along u, shared out so that one window weighs sigma
            wt = 1.0 / (config.wall_shift_sigma_m * math.sqrt(len(ks)))
            A = np.zeros((len(ks), n_unk))
            A[:, 0:nk] = B[ks] * u[0]
            A[:, nk:2 * nk] = B[ks] * u[1]
            rows.append(A * wt)
            rhs.append(((p[ks, :2] - w[ks, :2]) @ u + s_m) * wt)
    stats = {"wall_points": len(walls.points_m)}
    for name, v in found.items():
        stats[f"wall_windows_{name}"] = len(v)
        stats[f"wall_last_shift_{name}_rms_m"] = float(np.sqrt(np.mean(np.square(v)))) if v else 0.0
    if not rows:
        return np.zeros((0, n_unk)), np.zeros(0), stats, along_kf
    return np.vstack(rows), np.concatenate(rhs), stats, along_kf


def final_bundle_adjustment(workspace: Path, names: list[str], centres_m: np.ndarray,
                            world_rot: np.ndarray, points_m: np.ndarray, sigma_m: np.ndarray, order: np.ndarray,
                            config: GeorefConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict] | None:
    """Bundle-adjust the SfM model, started from the refined keyframe poses ``centres_m`` /
    ``world_rot`` and the carried ``points_m`` (rows as in ``sfm/export.npz``), with each keyframe's
    centre held to its refined position by a prior of its claimed ``sigma_m`` (along, across, up;
    floored at ``final_ba_sigma_floor_m``); intrinsics fixed, points free, one thread, seeded.
    Returns (centres, world_rot, points, reprojection errors, info), or None without the SfM model."""
    import pycolmap

    from geoloc_studio.mapping.sfm import solve_with_position_priors

    pose_priors = ((read_marker(workspace, "sfm") or {}).get("info") or {}).get("pose_priors") or {}
    model_dir = workspace / "sfm" / ("model_priors" if pose_priors.get("applied") else "model")
    if not (model_dir / "points3D.bin").is_file():
        return None
    rec = pycolmap.Reconstruction(str(model_dir))
    pids = sorted(rec.point3D_ids())
    if len(pids) != len(points_m) or rec.num_reg_images() != len(names):
        raise GeorefError(f"{model_dir}: the SfM model does not match sfm/export.npz "
                          f"({len(pids)} vs {len(points_m)} points)")
    origin = np.round(centres_m.mean(axis=0))  # small coordinates for the solver
    t = _tangents(centres_m, order)
    n = np.stack([t[:, 1], -t[:, 0]], 1)
    sig = np.maximum(np.nan_to_num(sigma_m, nan=1.0), config.final_ba_sigma_floor_m)
    by_name, row = {}, {nm: i for i, nm in enumerate(names)}
    for i, nm in enumerate(names):
        cov = np.zeros((3, 3))
        cov[:2, :2] = sig[i, 0] ** 2 * np.outer(t[i], t[i]) + sig[i, 1] ** 2 * np.outer(n[i], n[i])
        cov[2, 2] = sig[i, 2] ** 2
        by_name[nm] = (centres_m[i] - origin, cov)
    for iid in rec.reg_image_ids():
        img = rec.image(iid)
        i = row[img.name]
        r_cw = world_rot[i].T
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(r_cw), -r_cw @ (centres_m[i] - origin))
        rec.frame(img.frame_id).set_cam_from_world(img.camera_id, pose)
    for k, pid in enumerate(pids):
        rec.point3D(pid).xyz = points_m[k] - origin
    rec.update_point_3d_errors()
    err_before = float(np.median([rec.point3D(pid).error for pid in pids])) if pids else 0.0
    solve_with_position_priors(rec, by_name, config.final_ba_max_iterations, config.seed, 1, False, str(workspace),
                               robust_reprojection=config.final_ba_robust_reprojection)
    rec.update_point_3d_errors()
    new_centres = np.zeros_like(centres_m)
    new_rot = np.zeros_like(world_rot)
    for iid in rec.reg_image_ids():
        img = rec.image(iid)
        i = row[img.name]
        m = img.cam_from_world().matrix()
        new_rot[i] = m[:, :3].T
        new_centres[i] = -m[:, :3].T @ m[:, 3] + origin
    pts = np.array([rec.point3D(pid).xyz for pid in pids]).reshape(-1, 3) + origin
    errs = np.array([rec.point3D(pid).error for pid in pids], np.float64)
    # Position priors along a straight drive leave the rotation about the drive's line free (and
    # COLMAP's alignment to them picks one): turn the adjusted model about that line (its centroid,
    # its main direction) back to the refined cameras' roll, which georef levelled; rigid, so the
    # reprojection errors stay as solved. Only that angle: the refined yaws are carried ones.
    mid = new_centres.mean(axis=0)
    a = np.linalg.svd(new_centres - mid, full_matrices=False)[2][0]
    k = np.einsum("kij,klj->il", new_rot, world_rot)  # sum of N_i W_i^T: maximise trace(R(a, t) K)
    ax = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    angle = math.atan2(np.trace(ax @ k), np.trace(k) - a @ k @ a)
    back = np.cos(angle) * np.eye(3) + np.sin(angle) * ax + (1 - np.cos(angle)) * np.outer(a, a)
    new_centres = (new_centres - mid) @ back.T + mid
    pts = (pts - mid) @ back.T + mid
    new_rot = np.einsum("ij,kjl->kil", back, new_rot)
    moved = np.linalg.norm(new_centres - centres_m, axis=1)
    shift = np.linalg.norm(pts - points_m, axis=1)
    info = {"applied": True, "priors": len(by_name), "prior_sigma_median_m": float(np.median(sig[:, :2])),
            "roll_turned_back_deg": math.degrees(angle),
            "keyframe_shift_median_m": float(np.median(moved)), "keyframe_shift_max_m": float(moved.max()),
            "point_shift_median_m": float(np.median(shift)) if len(shift) else 0.0,
            "point_shift_p95_m": float(np.percentile(shift, 95)) if len(shift) else 0.0,
            # medians: a few points seen from nearly one direction run off (their error is huge;
            # cleanup drops them by their reprojection error)
            "reprojection_error_px_before": err_before,
            "reprojection_error_px_after": float(np.median(errs)) if len(errs) else 0.0}
    return new_centres, new_rot, pts, errs, info


def _facade_points(field: WallField, ground_m, points_m: np.ndarray, near: np.ndarray, dist_m: np.ndarray,
                   config: GeorefConfig) -> WallTerm:
    """The points that may be on a wall: high enough above the ground, close enough to their
    keyframe and within reach of a wall; at most ``wall_points_per_keyframe`` per keyframe."""
    hag = points_m[:, 2] - ground_m(points_m[:, 0], points_m[:, 1])
    level = field.level_index(np.where(np.isfinite(hag), hag, -1.0))
    cand = np.flatnonzero((hag > config.wall_min_height_m) & (level >= 0) & (dist_m < config.wall_max_range_m))
    d, _ = field.sample(points_m[cand, 0], points_m[cand, 1], level[cand])
    cand = cand[np.isfinite(d) & (np.abs(d) < config.wall_capture_m)]
    rng = np.random.default_rng(config.seed)
    cand = cand[rng.permutation(len(cand))]
    # keep the first few of each keyframe in the shuffled order: an even spread along the drive
    order = np.argsort(near[cand], kind="stable")
    cand = cand[order]
    first = np.searchsorted(near[cand], near[cand], side="left")
    keep = cand[np.arange(len(cand)) - first < config.wall_points_per_keyframe]
    return WallTerm(field, points_m[keep], near[keep], level[keep])


def _yaw_rotations(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Rotations about the vertical (k, 3, 3) that turn the local direction of travel of
    trajectory ``before`` into that of ``after`` (both (k, 3), time order)."""
    def heading(t):
        d = np.gradient(t[:, :2], axis=0)
        return np.arctan2(d[:, 1], d[:, 0])
    ang = np.angle(np.exp(1j * (heading(after) - heading(before))))
    c, s = np.cos(ang), np.sin(ang)
    R = np.zeros((len(ang), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return R


def _tangents(centres_m: np.ndarray, order: np.ndarray) -> np.ndarray:
    """Unit horizontal direction of travel at each keyframe (rows in ``centres_m`` order)."""
    t = np.zeros((len(centres_m), 2))
    if len(order) > 1:
        g = np.gradient(centres_m[order, :2], axis=0)
        t[order] = g / np.maximum(np.linalg.norm(g, axis=1), 1e-12)[:, None]
    return t


def _along_across(cov_m2: np.ndarray, centres_m: np.ndarray, order: np.ndarray) -> np.ndarray:
    """(k, 3) 1-sigma along the direction of travel, across it and up, from (k, 3, 3) covariances."""
    t = _tangents(centres_m, order)
    n = np.stack([t[:, 1], -t[:, 0]], 1)
    cxy = cov_m2[:, :2, :2]
    along = np.einsum("ki,kij,kj->k", t, cxy, t)
    across = np.einsum("ki,kij,kj->k", n, cxy, n)
    return np.sqrt(np.maximum(np.stack([along, across, cov_m2[:, 2, 2]], 1), 0.0))


def similarity_uncertainty(centres_m: np.ndarray, targets_m: np.ndarray, sigma_h_m: np.ndarray, sigma_v_m: np.ndarray,
                           inlier: np.ndarray, order: np.ndarray, travel_m: np.ndarray | None = None,
                           drift_per_m: float = 0.01) -> np.ndarray:
    """(k, 3) 1-sigma along / across / up of keyframes georeferenced by the similarity alone.

    Along the drive the similarity's freedom is a shift and a stretch (scale), across it a shift
    and a turn (yaw), up a shift and a tilt: per direction, the error is a + b d at distance d
    along the drive from the fixes' centroid; (a, b) has the covariance of the weighted line
    fit to the fixes' residuals, scaled by their scatter when it exceeds the stated sigmas. To
    that each keyframe adds the residuals' scatter and ``drift_per_m`` (monocular SfM's scale and
    heading drift: ~0.6 % measured on the sample's seg-001) times its ``travel_m`` from the
    nearest fix that fixes it.
    """
    t = _tangents(centres_m, order)
    n = np.stack([t[:, 1], -t[:, 0]], 1)
    out = np.full((len(centres_m), 3), np.nan)
    travel_m = np.zeros(len(centres_m)) if travel_m is None else travel_m
    sel = np.flatnonzero(inlier & np.isfinite(sigma_h_m) & np.all(np.isfinite(targets_m), 1))
    if len(sel) < 3:
        return out
    axis = np.mean(t[sel], axis=0)
    axis /= max(np.linalg.norm(axis), 1e-12)
    sv = np.where(np.isfinite(sigma_v_m), sigma_v_m, 2.0 * sigma_h_m)
    r = centres_m - targets_m
    for j, (res, sig) in enumerate(((np.einsum("ki,ki->k", r[:, :2], t), sigma_h_m),
                                    (np.einsum("ki,ki->k", r[:, :2], n), sigma_h_m), (r[:, 2], sv))):
        w = 1.0 / np.maximum(sig[sel], 0.02) ** 2
        d_all = (centres_m[:, :2] - np.average(centres_m[sel, :2], axis=0, weights=w)) @ axis
        X = np.stack([np.ones(len(sel)), d_all[sel]], 1)
        N = X.T @ (X * w[:, None])
        C = np.linalg.pinv(N)
        coef = C @ (X.T @ (w * res[sel]))
        chi2 = float(w @ (res[sel] - X @ coef) ** 2)
        C = C * max(1.0, chi2 / max(len(sel) - 2, 1))
        Xa = np.stack([np.ones(len(d_all)), d_all], 1)
        # a keyframe's own error beyond the fit: the scatter of the fixes' residuals about it, and
        # the SfM's drift with the travel from the nearest fix that fixes it
        scatter2 = float(np.mean((res[sel] - X @ coef) ** 2))
        out[:, j] = np.sqrt(np.maximum(np.einsum("ki,ij,kj->k", Xa, C, Xa), 0.0) + scatter2
                            + (drift_per_m * np.minimum(travel_m, 1e6)) ** 2)
    return out


def keyframe_along_scatter(centres_m: np.ndarray, stamps_s: np.ndarray, order: np.ndarray, half: int = 4) -> float:
    """A keyframe centre's own scatter along the drive (1 sigma, m), which no smooth correction
    removes: the distance travelled, as a function of the stamp, against a quadratic through the
    2 x ``half`` + 1 keyframes around each (a vehicle's speed is smooth over a second), each residual
    scaled by its leverage; robust (MAD). NaN with too few keyframes."""
    k = len(order)
    if k < 2 * half + 3:
        return math.nan
    c = centres_m[order]
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c[:, :2], axis=0), axis=1))])
    t = np.asarray(stamps_s, float)[order]
    res = []
    for i in range(half, k - half):
        sl = slice(i - half, i + half + 1)
        X = np.stack([np.ones(2 * half + 1), t[sl] - t[i], (t[sl] - t[i]) ** 2], 1)
        XtX = X.T @ X
        if np.linalg.cond(XtX) > 1e12:
            continue
        coef = np.linalg.solve(XtX, X.T @ arc[sl])
        h = float(np.linalg.solve(XtX, X[half]) @ X[half])
        res.append((arc[i] - coef[0]) / math.sqrt(max(1.0 - h, 1e-6)))
    if len(res) < 5:
        return math.nan
    r = np.asarray(res)
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def _beyond_reach(centres_m: np.ndarray, order: np.ndarray, observed: np.ndarray, reach_m: float) -> np.ndarray:
    """Keyframes farther than ``reach_m`` of travel from every ``observed`` one (all if none is)."""
    return _travel_to_observed(centres_m, order, observed) > reach_m


def _travel_to_observed(centres_m: np.ndarray, order: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """Distance of travel (m) from each keyframe to the nearest ``observed`` one (inf if none is)."""
    if not observed.any():
        return np.full(len(centres_m), np.inf)
    arc = np.zeros(len(centres_m))
    if len(order) > 1:
        arc[order] = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(centres_m[order, :2], axis=0), axis=1))])
    obs = np.sort(arc[observed])
    i = np.clip(np.searchsorted(obs, arc), 1, len(obs) - 1) if len(obs) > 1 else np.zeros(len(arc), int)
    return np.minimum(np.abs(arc - obs[i - 1 if len(obs) > 1 else i]), np.abs(arc - obs[i]))


ALONG_BACKING = ("gnss", "walls", "odometry", "sfm")  # what fixes a keyframe's along-track position, best first


def along_backing(centres_m: np.ndarray, order: np.ndarray, observed: dict[str, np.ndarray], reach_m: float) -> np.ndarray:
    """Per keyframe, what its along-track position rests on: ``gnss`` (within ``reach_m`` of travel
    of an RTK-grade fix), ``walls`` (of a window whose facades decided the along shift),
    ``odometry`` (inside a chain of odometry distances that reaches one of those: the distance
    from the anchor was measured) or ``sfm`` (the smoothness of the SfM trajectory alone)."""
    out = np.full(len(centres_m), "sfm", dtype="<U8")
    anchored = np.zeros(len(centres_m), bool)
    for name in ("walls", "gnss"):  # the better backing last, so it wins
        obs = observed.get(name)
        if obs is not None and obs.any():
            near = ~_beyond_reach(centres_m, order, obs, reach_m)
            out[near] = name
            anchored |= near
    odo = observed.get("odometry")
    if odo is not None and odo.any():
        run_id = np.cumsum(np.concatenate([[True], ~odo[order][1:] | ~odo[order][:-1]]))  # chains of covered keyframes
        for r in np.unique(run_id[odo[order]]):
            members = order[(run_id == r) & odo[order]]
            if anchored[members].any():
                out[members[out[members] == "sfm"]] = "odometry"
    return out


def _stretches(flag: np.ndarray, chainage_m: np.ndarray, order: np.ndarray) -> list[list[float]]:
    """Chainage [start, end] of each run of consecutive (time order) flagged keyframes."""
    stretches = []
    start = None
    for i in order:
        if flag[i] and start is None:
            start = last = float(chainage_m[i])
        elif flag[i]:
            last = float(chainage_m[i])
        elif start is not None:
            stretches.append([round(min(start, last), 1), round(max(start, last), 1)])
            start = None
    if start is not None:
        stretches.append([round(min(start, last), 1), round(max(start, last), 1)])
    return stretches


def uncertainty_summary(sig: np.ndarray, sfm_only: np.ndarray, chainage_m: np.ndarray, order: np.ndarray,
                        method: str, backing: np.ndarray | None = None, sfm_pose_priors: bool = False) -> dict:
    """The manifest's ``georef.uncertainty``: 1-sigma statistics, the stretches (chainage) whose
    along-track position rests on SfM alone, and those of each backing (:func:`along_backing`)."""
    stretches = _stretches(sfm_only, chainage_m, order)

    def stats(v):
        v = v[np.isfinite(v)]
        return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "max": float(v.max())} if len(v) else None
    out = {"method": method, "sigma_along_m": stats(sig[:, 0]), "sigma_across_m": stats(sig[:, 1]),
           "sigma_up_m": stats(sig[:, 2]), "along_sfm_only_m": stretches,
           "along_sfm_only_keyframes": int(sfm_only.sum())}
    if backing is not None:
        out["along_backed_by_m"] = {b: _stretches(backing == b, chainage_m, order) for b in ALONG_BACKING
                                    if (backing == b).any()}
        out["along_backed_by_keyframes"] = {b: int((backing == b).sum()) for b in ALONG_BACKING}
    # the SfM model itself was bundle-adjusted with every keyframe's fix as a prior (float fixes at
    # their metres of sigma): it is in the trajectory, not an along-track backing of its own
    out["sfm_pose_priors"] = sfm_pose_priors
    return out


def run_georef(workspace: Path, key: str, config: GeorefConfig = GeorefConfig(), what: str = "georeferencing",
               route_xy_m: np.ndarray | None = None, route_chainage_m: np.ndarray | None = None,
               ground_m=None, walls: WallField | None = None, odometry: OdometryTrack | None = None) -> dict:
    """Georeference ``sfm/export.npz`` with the fixes in ``keyframes.json``: the similarity,
    then (maps longer than ``min_refine_length_m``, with a route, ground or odometry given)
    :func:`refine_along_route`, with the facade points against ``walls`` (a
    :class:`~geoloc_studio.terrain.walls.WallField`) when it and ``ground_m`` are given, and the
    distances of the drive's wheel ``odometry`` when ``config.use_odometry``.

    Writes ``georef/model.npz`` (points, keyframe poses in the project CRS) and
    ``georef/georef.json`` (transform, correction, residuals, summary), then the stage marker.
    """
    from geoloc_studio.mapping.keyframes import load_keyframes

    workspace = Path(workspace)
    sfm = dict(np.load(workspace / "sfm" / "export.npz"))
    kf = {k["name"]: k for k in load_keyframes(workspace)["keyframes"]}
    names = [str(n) for n in sfm["image_names"]]
    cam_from_world = sfm["cam_from_world"]
    rot_wc = np.transpose(cam_from_world[:, :, :3], (0, 2, 1))
    centres = -np.einsum("kij,kj->ki", rot_wc, cam_from_world[:, :, 3])
    fixes = np.full((len(names), 3), np.nan)
    status = np.full(len(names), -1)
    sigma = np.full(len(names), np.nan)
    chain = np.array([kf[n]["chainage_m"] for n in names])
    for i, n in enumerate(names):
        fx = kf[n]["fix"]
        if fx is not None:
            fixes[i] = [fx["x_m"], fx["y_m"], fx["z_m"]]
            status[i] = fx["status"]
            sigma[i] = fx["sigma_h_m"] if fx["sigma_h_m"] is not None else np.nan
    sigma_v = np.full(len(names), np.nan)
    velocity = np.full((len(names), 3), np.nan)
    for i, n in enumerate(names):
        fx = kf[n]["fix"]
        if fx is not None and fx.get("sigma_v_m") is not None:
            sigma_v[i] = fx["sigma_v_m"]
        if fx is not None and fx.get("velocity_m_s") is not None:
            velocity[i] = fx["velocity_m_s"]
    result = estimate_georef(centres, rot_wc, fixes, status, sigma, chain, config, what)
    sim = result.sim
    from geoloc_studio.mapping.gnss_time import estimate_time_offset

    lever = np.array([0.0, 0.0, config.antenna_above_camera_m])
    inl = result.inlier & np.isfinite(sigma)
    offset = estimate_time_offset(np.where(inl[:, None], centres, np.nan), fixes - lever, velocity,
                                  np.maximum(np.where(inl, sigma, np.nan), config.sigma_floor_m),
                                  configured_s=config.gnss_time_offset_s)
    centres_w = sim.apply(centres)
    world_rot = np.einsum("ij,kjl->kil", sim.rotation, rot_wc)
    points_w = sim.apply(sfm["points"])
    summary = result.summary()
    stamps = np.array([kf[n]["stamp_s"] for n in names])
    order = np.argsort(stamps, kind="stable")
    length = float(np.linalg.norm(np.diff(centres_w[order, :2], axis=0), axis=1).sum()) if len(order) > 1 else 0.0
    refined = None
    sfm_marker = read_marker(workspace, "sfm") or {}
    pose_priors = (sfm_marker.get("info") or {}).get("pose_priors") or {}
    odo_at = None
    if odometry is not None and config.use_odometry:
        odo_at = odometry.at(stamps[order])
        if not np.isfinite(odo_at[0]).any():
            odo_at = None
    priors = ((route_xy_m is not None and config.route_lateral_sigma_m > 0)
              or (ground_m is not None and config.ground_sigma_m > 0) or odo_at is not None)
    if length >= config.min_refine_length_m and priors:
        keep = result.inlier.copy()
        if config.refine_with_float_fixes:  # every fix with a position, weighted by its own sigma
            keep |= (status >= 0) & np.isfinite(sigma) & np.all(np.isfinite(fixes), axis=1)
        tgt = np.where(keep[:, None], fixes - lever, np.nan)
        sig_h = np.maximum(np.nan_to_num(sigma, nan=1.0), config.sigma_floor_m)
        sig_z = np.maximum(np.where(np.isfinite(sigma_v), sigma_v, 2.0 * sig_h), config.sigma_floor_m)
        fsig = np.stack([sig_h, sig_h, sig_z], 1)
        # points follow the correction of their nearest keyframe, turned with its yaw change
        from scipy.spatial import cKDTree

        dist, near = cKDTree(centres_w[order]).query(points_w, k=1)
        term = None
        if walls is not None and ground_m is not None and config.wall_shift_sigma_m > 0:
            term = _facade_points(walls, ground_m, points_w, near, dist, config)
        prior_fixes = None
        if pose_priors.get("applied"):  # SfM's bundle adjustment took every fix with a sigma as a prior
            has_sigma = (status >= 0) & np.isfinite(sigma) & np.all(np.isfinite(fixes), axis=1)
            prior_fixes = (np.where(has_sigma[:, None], fixes - lever, np.nan)[order], fsig[order])
        delta, refined = refine_along_route(centres_w[order], tgt[order], fsig[order], route_xy_m, route_chainage_m,
                                            ground_m, config, walls=term, odometry=odo_at, prior_fixes=prior_fixes)
        if "odometry" in refined:
            refined["odometry"].update(odometry.summary())
        new_centres = centres_w[order] + delta
        points_w = moved_points(points_w, near, centres_w[order], new_centres)
        yaw = _yaw_rotations(centres_w[order], new_centres)
        world_rot[order] = np.einsum("kij,kjl->kil", yaw, world_rot[order])
        centres_w[order] = new_centres
        d = centres_w - (fixes - lever)
        res = np.linalg.norm(d, axis=1)
        inl = result.inlier & np.isfinite(res)
        refined["gnss_rmse_m"] = float(np.sqrt(np.mean(res[inl] ** 2))) if inl.any() else math.nan
        refined["gnss_rmse_h_m"] = float(np.sqrt(np.mean((d[inl, :2] ** 2).sum(1)))) if inl.any() else math.nan
        cov = refined.pop("keyframe_cov_m2")
        along_obs = {}
        for name, obs in refined.pop("along_observed").items():
            along_obs[name] = np.zeros(len(names), bool)
            along_obs[name][order] = obs
        cov_all = np.zeros((len(names), 3, 3))
        cov_all[order] = cov
        sig = _along_across(cov_all, centres_w, order)
        # the solve's covariance is the smooth correction's; each keyframe also has its own scatter
        # (from its stamps; where the odometry measured the distances between keyframes, their
        # residual says it better: it also holds what is correlated over a few keyframes)
        scatter = keyframe_along_scatter(centres_w, stamps, order)
        if "odometry" in refined:
            scatter = float(np.nanmax([scatter, refined["odometry"]["residual_rms_m"] / math.sqrt(2.0)]))
        if math.isfinite(scatter):
            sig[:, 0] = np.hypot(sig[:, 0], scatter)
        refined["keyframe_along_scatter_m"] = scatter
        method = ("refined solve (GNSS, lane, ground, walls, " + ("odometry, " if "odometry" in refined else "")
                  + "smoothness" + ("; SfM's GNSS pose priors" if refined.get("prior_fixes_in_covariance") else "")
                  + "; each keyframe's own scatter)")
        summary["similarity_rmse_m"] = summary["rmse_m"]
        summary["rmse_m"], summary["rmse_h_m"] = refined["gnss_rmse_m"], refined["gnss_rmse_h_m"]
        result.residual_m = np.where(np.isfinite(result.residual_m), res, np.nan)
    if refined is None:
        along_obs = {"gnss": result.inlier & (np.nan_to_num(sigma, nan=np.inf) <= config.along_fix_sigma_m)}
        sig = similarity_uncertainty(centres_w, fixes - lever, sigma, sigma_v, result.inlier, order,
                                     _travel_to_observed(centres_w, order, along_obs["gnss"]), config.sfm_drift_per_m)
        method = "similarity fit to the GNSS fixes"
    backing = along_backing(centres_w, order, along_obs, config.along_reach_m)
    sfm_only = backing == "sfm"
    if refined is not None and sfm_only.any() and (~sfm_only).any():
        # The smoothness of the correction is a model of the drift, not a measure of it: where
        # nothing measures the along-track position, monocular SfM drifts with the distance from
        # what does (0.1 % on the 160 m canyon, 0.6 % on seg-001, 2-4 % in the 245 m one)
        drift = config.sfm_drift_per_m * _travel_to_observed(centres_w, order, ~sfm_only)
        sig[sfm_only, 0] = np.hypot(sig[sfm_only, 0], drift[sfm_only])
    reproj = sfm["reproj_err_px"]
    if refined is not None and config.final_bundle_adjustment:
        import time

        t0 = time.perf_counter()
        done = final_bundle_adjustment(workspace, names, centres_w, world_rot, points_w, sig, order, config)
        if done is None:
            refined["final_bundle_adjustment"] = {"applied": False, "why": "no SfM model in the workspace"}
        else:
            centres_w, world_rot, points_w, reproj, refined["final_bundle_adjustment"] = done
            refined["final_bundle_adjustment"]["elapsed_s"] = round(time.perf_counter() - t0, 2)
            d = centres_w - (fixes - lever)  # the residual to GNSS of the cameras the pack keeps
            res = np.linalg.norm(d, axis=1)
            inl = result.inlier & np.isfinite(res)
            if inl.any():
                summary["rmse_m"] = refined["gnss_rmse_m"] = float(np.sqrt(np.mean(res[inl] ** 2)))
                summary["rmse_h_m"] = refined["gnss_rmse_h_m"] = float(np.sqrt(np.mean((d[inl, :2] ** 2).sum(1))))
            result.residual_m = np.where(np.isfinite(result.residual_m), res, np.nan)
    summary["refined"] = refined
    summary["gnss_time_offset"] = offset.to_dict()
    summary["uncertainty"] = uncertainty_summary(sig, sfm_only, chain, order, method, backing,
                                                 bool(pose_priors.get("applied")))
    out = workspace / "georef"
    out.mkdir(exist_ok=True)
    import io

    buf = io.BytesIO()
    np.savez(
        buf,
        image_names=sfm["image_names"],
        stamps_s=stamps,
        chainage_m=chain,
        centres_m=centres_w,
        world_from_cam_rot=world_rot,
        points_m=points_w,
        colors=sfm["colors"],
        track_len=sfm["track_len"],
        descriptors=sfm["descriptors"],
        reproj_err_px=reproj,
        sigma_along_m=sig[:, 0],
        sigma_across_m=sig[:, 1],
        sigma_up_m=sig[:, 2],
        along_sfm_only=sfm_only,
        along_backed_by=backing,
    )
    atomic_write_bytes(out / "model.npz", buf.getvalue())
    doc = {
        "transform": sim.to_dict(),
        "summary": summary,
        "residuals": [
            {"name": n, "chainage_m": float(chain[i]),
             "residual_m": None if np.isnan(result.residual_m[i]) else float(result.residual_m[i]),
             "used": bool(result.used[i]), "inlier": bool(result.inlier[i])}
            for i, n in enumerate(names)
        ],
    }
    atomic_write_text(out / "georef.json", json.dumps(doc, indent=1))
    mark_done(workspace, STAGE, key, [out / "model.npz", out / "georef.json"], summary)
    return summary
