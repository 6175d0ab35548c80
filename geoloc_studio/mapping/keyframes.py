"""Keyframe selection: the frames of a drive inside a segment (plus margin), one per ~1.5 m.

Spacing is measured by GNSS chainage where the fixes are good and by image motion where they
are not: the median sparse optical flow in the lower middle of the image (the road just ahead,
whose distance is fixed by the camera's mounting, so pixels per metre calibrated on the good
stretches hold in a narrow canyon and on an open square alike). Blurred frames (sharpness well
below that of their neighbours) and near-duplicates (no image motion, e.g. a stopped vehicle
with jittering GNSS) are skipped.
"""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from geoloc_studio.errors import InputError
from geoloc_studio.fsutil import atomic_write_bytes, atomic_write_text
from geoloc_studio.mapping.frames import Camera, Frame, GnssFix
from geoloc_studio.mapping.gnss_time import GOOD_SIGMA_H_M, MAX_LATERAL_M, fixes_at, good_fix_mask, place_frames
from geoloc_studio.mapping.stages import mark_done
from geoloc_studio.progress import Progress, check_cancel, report
from geoloc_studio.route.geometry import project_onto_route

STAGE = "keyframes"


@dataclass(frozen=True)
class KeyframeConfig:
    # Every 2nd frame of a drive with frames 0.8 m apart (0.75 m took every frame): the mapping's
    # cost grows with the keyframes squared, SIFT and matching with the keyframes, so 1.5 m built the
    # sample's seg-002 in 0.45x the time with the accuracy held on five scenes; it needs
    # SfmConfig.abs_pose_min_num_inliers 20 (docs/mapping.md, session 9)
    spacing_m: float = 1.5
    good_sigma_h_m: float = GOOD_SIGMA_H_M  # fixes at or below this (and status >= 0) give chainage
    max_lateral_m: float = MAX_LATERAL_M  # ... when this close to the route
    max_fix_gap_s: float = 1.0  # longer gaps between good fixes: chainage from image motion
    flow_px_per_keyframe: float | None = None  # None: spacing_m x calibrated px per metre
    fallback_flow_px: float = 12.0  # when no good stretch exists to calibrate on
    min_flow_px: float = 0.5  # less motion than this since the last keyframe: a duplicate
    blur_ratio: float = 0.4  # sharpness below blur_ratio x the median of its neighbours: blurred
    blur_window: int = 31  # frames in that running median (texture changes along a drive, blur does not last)
    flow_band: tuple[float, float, float, float] = (0.2, 0.8, 0.62, 0.97)  # x0, x1, y0, y1 (image fractions): the road ahead
    analysis_width_px: int = 320
    # a keyframe's GNSS position is the fix sequence interpolated at its stamp (+ the receiver's
    # time offset); a gap to a neighbouring fix longer than this is flagged
    fix_max_gap_s: float = 0.5
    gnss_time_offset_s: float = 0.0  # the receiver stamps this late ([mapping] gnss_time_offset_s)
    jpeg_quality: int = 95
    # Georeferencing needs good fixes at both ends; after a canyon RTK takes a while to fix
    # again, so each end of the window moves outwards (at most this far) until it holds them.
    min_good_stretch_m: float = 15.0
    max_extend_m: float = 60.0


def extend_window(
    window_m: tuple[float, float],
    segment_m: tuple[float, float],
    good_fix_chainage_m: np.ndarray,
    min_stretch_m: float,
    max_extend_m: float,
) -> tuple[float, float]:
    """``window_m`` with each end moved outwards (by at most ``max_extend_m``) until the good
    fixes between that end and the segment span at least ``min_stretch_m``.

    An end whose stretch already holds such fixes stays; when even the full extension holds
    fewer, the end goes as far as the last good fix found (georeferencing then judges).
    """
    lo, hi = window_m
    c = np.asarray(good_fix_chainage_m, float)
    out = []
    for end, inner, sign in ((lo, segment_m[0], -1.0), (hi, segment_m[1], 1.0)):
        side = c[(sign * (c - inner) >= 0) & (sign * (c - end) <= max_extend_m)]  # between segment and max reach
        within = side[sign * (side - end) <= 0]
        if (len(within) and np.ptp(within) >= min_stretch_m) or len(side) == 0:
            out.append(end)
            continue
        near = side[np.argmin(sign * (side - inner))]  # the good fix nearest the segment
        want = near + sign * min_stretch_m
        reach = side[np.argmax(sign * (side - inner))]
        new = want if sign * (reach - want) >= 0 else reach
        out.append(float(end + sign * min(max(sign * (new - end), 0.0), max_extend_m)))
    return out[0], out[1]


def place_drive_frames(stamps_s: np.ndarray, fixes: Sequence[GnssFix], route_xy_m: np.ndarray,
                       route_chainage_m: np.ndarray, config: KeyframeConfig = KeyframeConfig()
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(chainage of each stamp (NaN: cannot be placed), GNSS-backed flag, chainage of the good
    fixes) by :func:`~geoloc_studio.mapping.gnss_time.place_frames` from the good fixes."""
    if not len(fixes):
        return np.full(len(stamps_s), np.nan), np.zeros(len(stamps_s), bool), np.zeros(0)
    xy = np.array([[f.x_m, f.y_m] for f in fixes], float)
    finite = np.all(np.isfinite(xy), axis=1)
    chain_all, dist = np.full(len(fixes), np.nan), np.full(len(fixes), np.inf)
    if finite.any():
        proj = project_onto_route(xy[finite], route_xy_m, route_chainage_m)
        chain_all[finite], dist[finite] = proj.chainage_m, proj.distance_m
    good = good_fix_mask(np.array([f.status for f in fixes]), np.array([f.sigma_h_m for f in fixes], float), dist,
                         config.good_sigma_h_m, config.max_lateral_m) & finite
    fix_t = np.array([f.stamp_s for f in fixes], float)
    chain, backed = place_frames(stamps_s, fix_t[good], chain_all[good], config.max_fix_gap_s, config.gnss_time_offset_s)
    return chain, backed, chain_all[good]


def running_median(x: np.ndarray, window: int) -> np.ndarray:
    """Median of each element's neighbourhood of ``window`` elements (clipped at the ends)."""
    x = np.asarray(x, float)
    h = max(window // 2, 0)
    return np.array([np.median(x[max(0, i - h):i + h + 1]) for i in range(len(x))])


def select_keyframes(
    chainage_m: np.ndarray,
    gnss_backed: np.ndarray,
    flow_px: np.ndarray,
    sharpness: np.ndarray,
    config: KeyframeConfig,
) -> tuple[np.ndarray, dict]:
    """Indices of keyframes among candidate frames (in time order), and selection statistics.

    ``flow_px[i]`` is the median image motion from frame i-1 to i (``flow_px[0]`` unused).
    """
    n = len(chainage_m)
    if n == 0:
        return np.zeros(0, int), {"candidates": 0}
    flow = np.nan_to_num(np.asarray(flow_px, float), nan=0.0)
    flow[0] = 0.0
    cum_flow = np.cumsum(flow)
    dchain = np.abs(np.diff(chainage_m))
    pair_ok = gnss_backed[1:] & gnss_backed[:-1] & (dchain > 0.05)
    px_per_m = float(np.median(flow[1:][pair_ok] / dchain[pair_ok])) if pair_ok.sum() >= 5 else math.nan
    if config.flow_px_per_keyframe is not None:
        flow_step = config.flow_px_per_keyframe
    elif math.isfinite(px_per_m) and px_per_m > 0:
        flow_step = config.spacing_m * px_per_m
    else:
        flow_step = config.fallback_flow_px
    sharp_floor = config.blur_ratio * running_median(sharpness, config.blur_window)
    chosen: list[int] = []
    blurred = duplicates = 0
    for i in range(n):
        if sharpness[i] < sharp_floor[i]:
            blurred += 1
            continue
        if not chosen:
            chosen.append(i)
            continue
        last = chosen[-1]
        moved_px = cum_flow[i] - cum_flow[last]
        if moved_px < config.min_flow_px:
            duplicates += 1
            continue
        # Travel since the last keyframe, in metres or flow pixels, against its target; a frame a
        # little short of the target is taken when the next one would overshoot by more (with
        # frames 0.9 m apart and 0.75 m wanted, every frame, not every second one).
        if gnss_backed[i] and gnss_backed[last]:
            moved, target = abs(chainage_m[i] - chainage_m[last]), config.spacing_m
            moved_next = abs(chainage_m[i + 1] - chainage_m[last]) if i + 1 < n and gnss_backed[i + 1] else math.inf
        else:
            moved, target = moved_px, flow_step
            moved_next = cum_flow[i + 1] - cum_flow[last] if i + 1 < n else math.inf
        if moved >= target or (moved >= 0.5 * target and target - moved < moved_next - target):
            chosen.append(i)
    stats = {
        "candidates": n,
        "keyframes": len(chosen),
        "blurred": blurred,
        "duplicates": duplicates,
        "flow_px_per_m": px_per_m,
        "flow_px_per_keyframe": flow_step,
        "gnss_backed_share": float(np.mean(gnss_backed)),
    }
    return np.asarray(chosen, int), stats


def image_measures(images: Sequence[np.ndarray], analysis_width_px: int,
                   band: tuple[float, float, float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Sharpness (variance of the Laplacian) of each image and median flow (px, full
    resolution) from the previous image, by pyramidal Lucas-Kanade on corners inside ``band``
    (x0, x1, y0, y1 as fractions of the image; None: the whole image)."""
    import cv2

    sharp = np.zeros(len(images))
    flow = np.zeros(len(images))
    prev = None
    mask = None
    for i, img in enumerate(images):
        scale = analysis_width_px / img.shape[1]
        grey = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY)
        small = cv2.resize(grey, (analysis_width_px, round(img.shape[0] * scale)), interpolation=cv2.INTER_AREA)
        sharp[i] = cv2.Laplacian(small, cv2.CV_64F).var()
        if band is not None and mask is None:
            h, w = small.shape
            mask = np.zeros((h, w), np.uint8)
            mask[int(band[2] * h):int(band[3] * h), int(band[0] * w):int(band[1] * w)] = 255
        if prev is not None:
            pts = cv2.goodFeaturesToTrack(prev, maxCorners=300, qualityLevel=0.01, minDistance=7, mask=mask)
            if pts is not None and len(pts) >= 8:
                nxt, st, _ = cv2.calcOpticalFlowPyrLK(prev, small, pts, None, winSize=(21, 21), maxLevel=3)
                ok = st.ravel() == 1
                if ok.sum() >= 8:
                    flow[i] = float(np.median(np.linalg.norm((nxt - pts)[ok].reshape(-1, 2), axis=1))) / scale
        prev = small
    return sharp, flow


def run_keyframes(
    frames: Sequence[Frame],
    fixes: Sequence[GnssFix],
    camera: Camera,
    route_xy_m: np.ndarray,
    route_chainage_m: np.ndarray,
    window_m: tuple[float, float],
    workspace: Path,
    key: str,
    config: KeyframeConfig = KeyframeConfig(),
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    segment_m: tuple[float, float] | None = None,
) -> dict:
    """Select keyframes of ``frames`` whose chainage lies in ``window_m`` (segment +- margin).

    With ``segment_m`` (the segment's own chainage) the window ends move outwards where
    needed to take in good GNSS fixes (:func:`extend_window`).

    Writes ``keyframes/NNNNN.jpg`` and ``keyframes.json`` (camera, and per keyframe its image
    name, stamp, chainage, GNSS-backed flag and the fix sequence read at its stamp, see
    :func:`~geoloc_studio.mapping.gnss_time.fixes_at`) under ``workspace``, then the
    stage marker. Returns the selection statistics.
    """
    import cv2

    workspace = Path(workspace)
    if len(frames) == 0:
        raise InputError("keyframes: the drive has no image frames")
    stamps = np.array([f.stamp_s for f in frames], float)
    order = np.argsort(stamps, kind="stable")
    chain, backed, fix_chain = place_drive_frames(stamps[order], fixes, route_xy_m, route_chainage_m, config)
    requested = tuple(window_m)
    if segment_m is not None:
        window_m = extend_window(window_m, segment_m, fix_chain, config.min_good_stretch_m, config.max_extend_m)
    inside = (chain >= window_m[0]) & (chain <= window_m[1])  # NaN (unplaceable) is outside
    cand = order[inside]
    if len(cand) < 2:
        raise InputError(
            f"keyframes: only {len(cand)} frames of the drive fall in chainage "
            f"{window_m[0]:.0f}-{window_m[1]:.0f} m (does the drive cover the segment, with good GNSS at its ends?)"
        )
    images = []
    for k, i in enumerate(cand):
        check_cancel(cancel, "keyframes")
        images.append(frames[i].rgb())
        if k % 50 == 0:
            report(progress, 0.4 * k / len(cand), f"decoding frame {k}/{len(cand)}")
    report(progress, 0.4, f"sharpness and optical flow of {len(cand)} frames")
    sharp, flow = image_measures(images, config.analysis_width_px, config.flow_band)
    sel, stats = select_keyframes(chain[inside], backed[inside], flow, sharp, config)
    at = fixes_at(stamps[cand[sel]], fixes, config.fix_max_gap_s, config.gnss_time_offset_s)
    stats["fix_gaps_flagged"] = int((at.flagged & at.valid).sum())
    stats["fix_max_gap_s"] = float(np.max(at.gap_s[at.valid])) if at.valid.any() else None
    stats["gnss_time_offset_s"] = config.gnss_time_offset_s
    out_dir = workspace / "keyframes"
    out_dir.mkdir(parents=True, exist_ok=True)
    for old in out_dir.glob("*.jpg"):
        old.unlink()
    records = []
    outputs = []
    for k, s in enumerate(sel):
        check_cancel(cancel, "keyframes")
        i = cand[s]
        name = f"{k:05d}.jpg"
        _ok, buf = cv2.imencode(".jpg", images[s][:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, config.jpeg_quality])
        atomic_write_bytes(out_dir / name, buf.tobytes())
        outputs.append(out_dir / name)
        records.append({
            "name": name,
            "frame_index": int(i),
            "stamp_s": float(frames[i].stamp_s),
            "chainage_m": float(chain[inside][s]),
            "gnss_backed": bool(backed[inside][s]),
            "fix": at.record(k),
        })
        report(progress, 0.5 + 0.5 * k / max(len(sel), 1), f"writing keyframe {k}/{len(sel)}")
    h, w = images[0].shape[:2]
    if (w, h) != (camera.width_px, camera.height_px):
        raise InputError(f"keyframes: images are {w}x{h} px but the camera info says {camera.width_px}x{camera.height_px}")
    stats["window_m"] = [float(window_m[0]), float(window_m[1])]
    stats["requested_window_m"] = [float(requested[0]), float(requested[1])]
    doc = {"camera": camera.to_dict(), "window_m": list(window_m), "stats": stats, "keyframes": records}
    atomic_write_text(workspace / "keyframes.json", json.dumps(doc, indent=1))
    outputs.append(workspace / "keyframes.json")
    mark_done(workspace, STAGE, key, outputs, stats)
    return stats


def load_keyframes(workspace: Path) -> dict:
    path = Path(workspace) / "keyframes.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read keyframes ({exc})", path) from exc
