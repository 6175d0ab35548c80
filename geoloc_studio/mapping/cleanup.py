"""Cleanup of a georeferenced model: corridor crop, short tracks and high reprojection errors
dropped, open3d statistical outlier removal, a voxel filter that keeps the best-observed point
of each voxel (so every kept point keeps its own descriptor), and a point budget per 100 m that
keeps the longest tracks in every stretch of the route (the pack-size lever).
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from geoloc_studio.fsutil import atomic_write_bytes
from geoloc_studio.mapping.stages import mark_done
from geoloc_studio.route.geometry import project_onto_route

STAGE = "cleanup"


@dataclass(frozen=True)
class CleanupConfig:
    # Wide on purpose: in a canyon the walls are all a camera sees, so nothing is lost, but
    # where the street opens onto a square what it sees stands across it (on the sample's
    # seg-001, with the relocaliser's wide retry, 99 % of the QA frames relocalise instead of
    # 89 %, the pack 3 % larger).
    corridor_half_width_m: float = 150.0
    look_ahead_m: float = 150.0  # kept beyond the window ends: cameras there look ahead
    below_camera_m: float = 4.0  # points further below the lowest camera are dropped
    above_camera_m: float = 40.0
    min_track_len: int = 3
    max_reproj_err_px: float = 2.0
    outlier_neighbours: int = 20
    outlier_std_ratio: float = 2.0
    # "global": open3d's test (a point whose mean distance to its neighbours exceeds the cloud's
    # mean + outlier_std_ratio sigmas); "depth": the same test on that distance divided by the
    # point's distance to the nearest keyframe, as points seen from afar are as sparse as their
    # range makes them (the far field beyond the run's end, which the last QA frames look into)
    outlier_test: str = "global"
    voxel_m: float = 0.10
    # the second paper's 0.15 MB per 100 m of segment: 1200 points (32-byte descriptors) per
    # 100 m of route, longest tracks first (docs/mapping.md: the size/quality curve)
    max_points_per_100m: int | None = 1200
    # the budget beyond the segment's window (its look-ahead: what the cameras at its ends see
    # across a square); None: the same as inside
    max_points_per_100m_outside: int | None = None
    budget_bin_m: float = 10.0


def clean_points(
    points_m: np.ndarray,
    track_len: np.ndarray,
    reproj_err_px: np.ndarray,
    camera_centres_m: np.ndarray,
    route_xy_m: np.ndarray,
    route_chainage_m: np.ndarray,
    window_m: tuple[float, float],
    config: CleanupConfig = CleanupConfig(),
) -> tuple[np.ndarray, dict]:
    """Indices of the points to keep, and how many each step removed (``camera_centres_m``:
    the keyframes' centres, (n, 3))."""
    import open3d as o3d

    n0 = len(points_m)
    camera_centres_m = np.asarray(camera_centres_m, float).reshape(-1, 3)
    camera_z_m = camera_centres_m[:, 2]
    on_route = project_onto_route(points_m[:, :2], route_xy_m, route_chainage_m)
    chain, offset = on_route.chainage_m, on_route.distance_m
    keep = (
        (offset <= config.corridor_half_width_m)
        & (chain >= window_m[0] - config.look_ahead_m) & (chain <= window_m[1] + config.look_ahead_m)
        & (points_m[:, 2] >= camera_z_m.min() - config.below_camera_m)
        & (points_m[:, 2] <= camera_z_m.max() + config.above_camera_m)
    )
    stats = {"input": n0, "corridor_removed": int(n0 - keep.sum())}
    tracks_ok = (track_len >= config.min_track_len) & (reproj_err_px <= config.max_reproj_err_px)
    stats["short_track_removed"] = int((keep & ~tracks_ok).sum())
    idx = np.flatnonzero(keep & tracks_ok)
    if len(idx) > config.outlier_neighbours:
        if config.outlier_test == "depth":
            inl = _depth_relative_inliers(points_m[idx], camera_centres_m, config)
        elif config.outlier_test == "global":
            pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_m[idx] - points_m[idx].mean(0)))
            _, inl = pcd.remove_statistical_outlier(config.outlier_neighbours, config.outlier_std_ratio)
        else:
            raise ValueError(f"CleanupConfig.outlier_test: {config.outlier_test!r} is neither 'global' nor 'depth'")
        stats["statistical_outliers_removed"] = int(len(idx) - len(inl))
        idx = idx[np.asarray(inl, np.int64)]
    if config.voxel_m > 0 and len(idx):
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_m[idx] - points_m[idx].mean(0)))
        lo, hi = pcd.get_min_bound() - config.voxel_m, pcd.get_max_bound() + config.voxel_m
        _, _, traced = pcd.voxel_down_sample_and_trace(config.voxel_m, lo, hi)
        best = [int(np.asarray(v)[np.argmax(track_len[idx][np.asarray(v)])]) for v in traced]
        stats["voxel_merged"] = int(len(idx) - len(best))
        idx = idx[np.sort(np.asarray(best, np.int64))]
    if config.max_points_per_100m is not None and len(idx):
        per_bin = max(1, int(round(config.max_points_per_100m * config.budget_bin_m / 100.0)))
        outside = config.max_points_per_100m if config.max_points_per_100m_outside is None \
            else config.max_points_per_100m_outside
        per_bin_out = max(1, int(round(outside * config.budget_bin_m / 100.0)))
        bins = np.floor(chain[idx] / config.budget_bin_m).astype(np.int64)
        # a bin is outside when it lies wholly beyond the window's ends
        lo_bin, hi_bin = np.floor(window_m[0] / config.budget_bin_m), np.ceil(window_m[1] / config.budget_bin_m)
        # Longest tracks first, then lowest reprojection error.
        order = np.lexsort((reproj_err_px[idx], -track_len[idx]))
        taken = np.zeros(len(idx), bool)
        counts: dict[int, int] = {}
        for o in order:
            b = int(bins[o])
            if counts.get(b, 0) < (per_bin if lo_bin <= b < hi_bin else per_bin_out):
                counts[b] = counts.get(b, 0) + 1
                taken[o] = True
        stats["budget_removed"] = int(len(idx) - taken.sum())
        idx = idx[taken]
    stats["kept"] = int(len(idx))
    return idx, stats


def _depth_relative_inliers(points_m: np.ndarray, centres_m: np.ndarray, config: CleanupConfig) -> np.ndarray:
    """Indices of the points whose mean distance to their ``outlier_neighbours`` nearest, over
    their distance to the nearest keyframe, is within the cloud's mean + ``outlier_std_ratio``
    standard deviations of that ratio (open3d's statistical test, range-relative)."""
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(points_m).query(points_m, k=config.outlier_neighbours + 1)
    spread = dist[:, 1:].mean(axis=1)
    depth, _ = cKDTree(centres_m).query(points_m)
    ratio = spread / np.maximum(depth, 1.0)
    return np.flatnonzero(ratio <= ratio.mean() + config.outlier_std_ratio * ratio.std())


def run_cleanup(workspace: Path, key: str, route_xy_m: np.ndarray, route_chainage_m: np.ndarray,
                window_m: tuple[float, float], config: CleanupConfig = CleanupConfig()) -> dict:
    """Clean ``georef/model.npz`` into ``cleanup/model.npz`` (same arrays, fewer points)."""
    workspace = Path(workspace)
    with np.load(workspace / "georef" / "model.npz", allow_pickle=False) as z:
        m = {k: z[k] for k in z.files}
    idx, stats = clean_points(m["points_m"], m["track_len"], m["reproj_err_px"], m["centres_m"],
                              route_xy_m, route_chainage_m, window_m, config)
    for k in ("points_m", "colors", "track_len", "descriptors", "reproj_err_px"):
        m[k] = m[k][idx]
    out = workspace / "cleanup"
    out.mkdir(exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **m)
    atomic_write_bytes(out / "model.npz", buf.getvalue())
    atomic_write_bytes(out / "cleanup.json", json.dumps(stats, indent=1).encode())
    mark_done(workspace, STAGE, key, [out / "model.npz", out / "cleanup.json"], stats)
    return stats
