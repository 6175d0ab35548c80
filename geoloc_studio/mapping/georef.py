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
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geoloc_studio.errors import GeolocError
from geoloc_studio.fsutil import atomic_write_bytes, atomic_write_text
from geoloc_studio.mapping.stages import mark_done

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
    def from_dict(cls, d: dict) -> "Similarity":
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
    f = np.asarray(fixes_m, float)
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


def run_georef(workspace: Path, key: str, config: GeorefConfig = GeorefConfig(), what: str = "georeferencing") -> dict:
    """Georeference ``sfm/export.npz`` with the fixes in ``keyframes.json``.

    Writes ``georef/model.npz`` (points, keyframe poses in the project CRS) and
    ``georef/georef.json`` (transform, residuals, summary), then the stage marker.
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
    result = estimate_georef(centres, rot_wc, fixes, status, sigma, chain, config, what)
    sim = result.sim
    out = workspace / "georef"
    out.mkdir(exist_ok=True)
    world_rot = np.einsum("ij,kjl->kil", sim.rotation, rot_wc)
    import io

    buf = io.BytesIO()
    np.savez(
        buf,
        image_names=sfm["image_names"],
        stamps_s=np.array([kf[n]["stamp_s"] for n in names]),
        chainage_m=chain,
        centres_m=sim.apply(centres),
        world_from_cam_rot=world_rot,
        points_m=sim.apply(sfm["points"]),
        colors=sfm["colors"],
        track_len=sfm["track_len"],
        descriptors=sfm["descriptors"],
        reproj_err_px=sfm["reproj_err_px"],
    )
    atomic_write_bytes(out / "model.npz", buf.getvalue())
    doc = {
        "transform": sim.to_dict(),
        "summary": result.summary(),
        "residuals": [
            {"name": n, "chainage_m": float(chain[i]), "residual_m": None if np.isnan(result.residual_m[i]) else float(result.residual_m[i]),
             "used": bool(result.used[i]), "inlier": bool(result.inlier[i])}
            for i, n in enumerate(names)
        ],
    }
    atomic_write_text(out / "georef.json", json.dumps(doc, indent=1))
    mark_done(workspace, STAGE, key, [out / "model.npz", out / "georef.json"], result.summary())
    return result.summary()
