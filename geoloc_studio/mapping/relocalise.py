"""Relocalisation of query frames against a map pack: SIFT -> matches against the descriptors
of the tiles near a position prior -> pycolmap LO-RANSAC PnP + refinement -> pose in the
project CRS, with its error against a reference trajectory where one exists.

A PnP pose is accepted only when it passes every check of :class:`PoseChecks`: enough inliers
and inlier ratio, its own position uncertainty (from the inliers' geometry), agreement with
the drive's motion (the poses accepted in the last seconds, extrapolated), and with the drive's
GNSS where a fix is good. A frame looking into an open square matches a few far points: PnP
then returns a pose metres off on 25-66 inliers, which the inlier counts alone accepted.
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from geoloc_studio.fsutil import sha256_file
from geoloc_studio.mapping.features import opencv_sift
from geoloc_studio.mapping.frames import Frame, GnssFix
from geoloc_studio.mapping.mappack import MapPack
from geoloc_studio.progress import Progress, check_cancel, report


@dataclass(frozen=True)
class RelocConfig:
    search_radius_m: float = 35.0
    ratio: float = 0.85  # Lowe ratio test on the PCA-compressed descriptors
    max_num_features: int = 4000
    # query SIFT: "opencv" (cv2.SIFT, its descriptors turned into the RootSIFT bytes COLMAP
    # stores; the same keypoints match the map's descriptors) or "colmap" (pycolmap's, 3-5x slower)
    extractor: str = "opencv"
    contrast_threshold: float = 0.02  # cv2.SIFT's; its 0.04 default finds ~35 % fewer keypoints than COLMAP's
    # the query image is resized by this before OpenCV's SIFT (0.5 drops the finest scale, as
    # COLMAP's first_octave = 0 would); keypoints are mapped back to full resolution. None: the
    # scale of the pack's own SIFT (1.0 for a map built at first octave -1, 0.5 at 0): a query's
    # finer keypoints have nothing to match in a map without them, and crowd out the rest
    # (docs/mapping.md: an octave-0 canyon 57 -> 59 of 59 frames, extraction ~2x faster)
    query_scale: float | None = None
    # a frame that query_scale < 1 does not place is extracted again at full resolution (the
    # far facades' fine texture is what places some canyon frames)
    full_resolution_retry: bool = True
    # tracking (0 or 1: off): after an accepted pose, the next frames follow its inliers'
    # keypoints with pyramidal Lucas-Kanade (cv2.calcOpticalFlowPyrLK, started where the drive's
    # motion puts them) and PnP against the same map points, under the same checks; SIFT again on
    # every track_every-th frame, when the tracked inliers fall below track_min_inliers, or when
    # the last accepted pose is older than track_max_gap_s (docs/mapping.md: 0.40-0.56x the time
    # of SIFT on every frame on the canyons and the street, median error +0.02 m on the canyon;
    # SIFT on every 5th frame put that median over 0.10 m)
    track_every: int = 3
    track_min_inliers: int = 40
    track_max_gap_s: float = 0.6
    track_fb_max_px: float = 1.0  # forward-backward consistency of a tracked keypoint
    track_window_px: int = 21  # Lucas-Kanade window
    ransac_max_error_px: float = 6.0
    min_inliers: int = 25
    min_inlier_ratio: float = 0.15
    max_speed_m_s: float = 15.0  # the search widens by this much per second since the last pose
    max_search_radius_m: float = 150.0  # beyond this the whole pack is searched
    # a frame the near tiles do not place is tried once more against the tiles this far: where
    # the street opens onto a square, what the camera sees stands across it
    wide_search_radius_m: float = 120.0
    num_threads: int = 2
    # COLMAP's RANSAC default (-1) seeds itself from std::random_device on every estimate: the
    # same frame against the same pack could take another inlier set from one run to the next
    seed: int = 0
    # the pose's own 1-sigma position (worst axis, from the inliers' geometry and residuals):
    # few, far inliers leave the camera free along its view axis
    max_position_sigma_m: float = 0.3
    # motion check (check_motion): the poses accepted within track_max_age_s, fitted with a constant velocity
    # and extrapolated; an accepted pose is taken to be within pose_error_m of the truth, the
    # vehicle to accelerate by at most max_accel_m_s2
    track_max_age_s: float = 2.0
    pose_error_m: float = 0.25
    max_accel_m_s2: float = 3.0
    # GNSS check: a fix read at the frame's stamp, no worse than this sigma, must be within
    # gnss_gate_sigmas of it (+ pose_error_m); worse fixes check nothing
    gnss_gate_max_sigma_h_m: float = 1.0
    gnss_gate_sigmas: float = 3.0
    gnss_time_offset_s: float = 0.0
    check_motion: bool = True  # the motion and GNSS checks (off: any PnP pose with enough inliers)


@dataclass
class FrameResult:
    stamp_s: float
    success: bool
    matches: int
    inliers: int
    x_m: float = math.nan
    y_m: float = math.nan
    z_m: float = math.nan
    error_m: float = math.nan  # 3D position error against the reference
    error_h_m: float = math.nan
    ms: float = math.nan
    sigma_m: float = math.nan  # the pose's own 1-sigma position (worst axis)
    rejected: str = ""  # why a PnP pose was not accepted: inliers, uncertain, motion, gnss
    # how the correspondences with the map were found: "sift" (descriptors matched against the
    # tiles) or "tracked" (the previous accepted frame's inliers followed by optical flow)
    placed_by: str = ""


@dataclass
class RelocSummary:
    frames: int
    succeeded: int
    success_rate: float
    median_error_m: float
    p95_error_m: float
    median_error_h_m: float
    mean_ms: float
    with_reference: int
    rejected: dict  # reason -> frames whose PnP pose a check rejected
    ms_by_step: dict  # mean per frame: image decode, SIFT, tile loading, matching, PnP + checks, tracking
    placed_by: dict = dataclasses.field(default_factory=dict)  # "sift" / "tracked" -> relocalised frames

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Candidate:
    """One PnP attempt: the pose (camera centre in the project CRS) and what it rests on."""

    matches: int
    inliers: int
    centre_m: np.ndarray | None = None
    sigma_m: float = math.nan
    rejected: str = ""  # empty: accepted
    placed_by: str = "sift"
    # the inliers (keypoints in COLMAP's pixels, their map points pack-local) and the pose: what
    # the next frame's tracking follows
    inlier_xy_px: np.ndarray | None = None
    inlier_points_local: np.ndarray | None = None
    cam_from_world: object = None

    @property
    def ok(self) -> bool:
        return self.centre_m is not None and not self.rejected


class Relocaliser:
    """Relocalises single frames against one map pack (tiles cached across frames)."""

    def __init__(self, pack: MapPack, config: RelocConfig = RelocConfig()):
        import pycolmap

        self.pack = pack
        self.config = config
        if config.extractor == "opencv":
            import cv2

            self._cv_sift = cv2.SIFT_create(nfeatures=config.max_num_features,
                                            contrastThreshold=config.contrast_threshold)
        elif config.extractor == "colmap":
            opts = pycolmap.FeatureExtractionOptions(num_threads=config.num_threads, use_gpu=False)
            opts.sift.max_num_features = config.max_num_features
            self._extractor = pycolmap.FeatureExtractor.create(opts, pycolmap.Device.cpu)
        else:
            raise ValueError(f"RelocConfig.extractor: {config.extractor!r} is neither 'opencv' nor 'colmap'")
        self.query_scale = config.query_scale if config.query_scale is not None else pack_query_scale(pack)
        cam = pack.camera
        self._camera = pycolmap.Camera(model="PINHOLE", width=cam.width_px, height=cam.height_px, params=cam.params)
        self._est = pycolmap.AbsolutePoseEstimationOptions()
        self._est.ransac.max_error = config.ransac_max_error_px
        self._est.ransac.random_seed = config.seed
        self._ref = pycolmap.AbsolutePoseRefinementOptions()
        self._tiles: dict[tuple[str, ...], tuple] = {}  # the last two tile sets (near and wide)
        self.time_s = {"extract": 0.0, "tiles": 0.0, "match": 0.0, "pose": 0.0, "track": 0.0}

    def _map_near(self, prior_xy_m: np.ndarray | None, radius_m: float):
        names = tuple(sorted(self.pack.tiles_near(prior_xy_m, radius_m)))
        if not names:
            names = tuple(sorted(t["name"] for t in self.pack.tiles))
        if names not in self._tiles:
            data = self.pack.load(list(names))
            while len(self._tiles) >= 2:
                del self._tiles[next(iter(self._tiles))]
            desc = self.pack.codec.decode(data.descriptors)
            self._tiles[names] = (data.points_m - self.pack.origin_m, desc, (desc ** 2).sum(axis=1))
        return self._tiles[names]

    def locate(self, image_rgb: np.ndarray, prior_xy_m: np.ndarray | None, radius_m: float | None = None,
               retry_radius_m: float | None = None, check=None, grey: np.ndarray | None = None) -> Candidate:
        """The pose of one image, matched against the tiles within ``radius_m`` (default
        ``search_radius_m``) of the prior; if that gives no accepted pose and ``retry_radius_m``
        is larger, against the tiles within it. ``check(centre_m) -> reason or ""`` is the
        caller's consistency check (motion, GNSS) applied to each attempt. With ``query_scale``
        < 1 and ``full_resolution_retry``, a frame not placed so is tried again at full resolution."""
        if grey is None:
            grey = to_grey(image_rgb)
        scale = self.query_scale if self.config.extractor == "opencv" else 1.0
        result = self._locate_at(grey, scale, prior_xy_m, radius_m, retry_radius_m, check)
        if not result.ok and scale != 1.0 and self.config.full_resolution_retry:
            full = self._locate_at(grey, 1.0, prior_xy_m, radius_m, retry_radius_m, check)
            if full.ok or full.inliers > result.inliers:
                result = full
        return result

    def _locate_at(self, grey: np.ndarray, scale: float, prior_xy_m: np.ndarray | None, radius_m: float | None,
                   retry_radius_m: float | None, check) -> Candidate:
        t0 = time.perf_counter()
        kp, desc = self._extract(grey, scale)
        self.time_s["extract"] += time.perf_counter() - t0
        if len(kp) < self.config.min_inliers:
            return Candidate(0, 0, rejected="inliers")
        q = self.pack.codec.project(desc).astype(np.float32)
        radius = radius_m or self.config.search_radius_m
        result = self._pose(kp, q, prior_xy_m, radius, check)
        if not result.ok and prior_xy_m is not None and retry_radius_m is not None and retry_radius_m > radius:
            wide = self._pose(kp, q, prior_xy_m, retry_radius_m, check)
            # a wide attempt that finds nothing better keeps the near attempt's account of the frame
            if wide.ok or wide.inliers > result.inliers:
                result = wide
        return result

    def track(self, prev_grey: np.ndarray, prev: Candidate, grey: np.ndarray, predicted_centre_m: np.ndarray | None,
              check=None) -> Candidate:
        """The pose of ``grey`` from the accepted frame before it: ``prev``'s inlier keypoints
        followed into this image by pyramidal Lucas-Kanade (each started where the map point
        projects from the pose the drive's motion predicts: ``predicted_centre_m``, ``prev``'s
        rotation), kept when tracking back lands within ``track_fb_max_px`` of where it
        started, then PnP against the same map points with :meth:`_pose`'s checks."""
        import cv2

        cfg = self.config
        t0 = time.perf_counter()
        xy0 = prev.inlier_xy_px - 0.5  # OpenCV's pixel centres
        pts = prev.inlier_points_local
        guess = xy0.copy()
        if predicted_centre_m is not None:
            rot = prev.cam_from_world.rotation.matrix()
            t_cw = -rot @ (np.asarray(predicted_centre_m, float) - self.pack.origin_m)
            xc = pts @ rot.T + t_cw
            fx, fy, cx, cy = self.pack.camera.params
            ahead = xc[:, 2] > 0.5
            with np.errstate(divide="ignore", invalid="ignore"):
                proj = np.stack([fx * xc[:, 0] / xc[:, 2] + cx, fy * xc[:, 1] / xc[:, 2] + cy], 1) - 0.5
            guess[ahead] = proj[ahead]
        h, w = grey.shape
        inside = (guess[:, 0] >= 0) & (guess[:, 0] < w) & (guess[:, 1] >= 0) & (guess[:, 1] < h)
        xy0, pts, guess = xy0[inside], pts[inside], guess[inside]
        if len(xy0) < cfg.min_inliers:
            self.time_s["track"] += time.perf_counter() - t0
            return Candidate(0, 0, rejected="inliers", placed_by="tracked")
        lk = {"winSize": (cfg.track_window_px, cfg.track_window_px), "maxLevel": 3,
              "criteria": (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)}
        p0 = xy0.astype(np.float32).reshape(-1, 1, 2)
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev_grey, grey, p0, guess.astype(np.float32).reshape(-1, 1, 2),
                                              flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **lk)
        back, st2, _ = cv2.calcOpticalFlowPyrLK(grey, prev_grey, p1, p0.copy(), flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **lk)
        fb = np.linalg.norm((back - p0).reshape(-1, 2), axis=1)
        good = (st1.reshape(-1) == 1) & (st2.reshape(-1) == 1) & (fb <= cfg.track_fb_max_px)
        xy1 = p1.reshape(-1, 2).astype(np.float64)[good] + 0.5
        self.time_s["track"] += time.perf_counter() - t0
        if good.sum() < cfg.min_inliers:
            return Candidate(int(good.sum()), 0, rejected="inliers", placed_by="tracked")
        cand = self._solve(xy1, pts[good], check)
        cand.placed_by = "tracked"
        return cand

    def _extract(self, grey: np.ndarray, scale: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints (n, 2) in COLMAP's pixel convention and their SIFT descriptors (n, 128) as
        COLMAP stores them (L1-root normalised, x512, uint8); OpenCV's SIFT runs on the image
        resized by ``scale`` (default ``query_scale``)."""
        if self.config.extractor == "colmap":
            kp, desc = self._extractor.extract_from_uint8_array(grey)
            return (np.array([(k.x, k.y) for k in kp], np.float64).reshape(-1, 2),
                    np.asarray(desc.data, np.uint8).reshape(-1, 128))
        return opencv_sift(self._cv_sift, grey, self.query_scale if scale is None else scale)

    def _pose(self, kp: np.ndarray, q: np.ndarray, prior_xy_m: np.ndarray | None, radius_m: float,
              check) -> Candidate:
        cfg = self.config
        t0 = time.perf_counter()
        pts_local, map_desc, map_sq = self._map_near(prior_xy_m, radius_m)
        t1 = time.perf_counter()
        self.time_s["tiles"] += t1 - t0
        if len(pts_local) < cfg.min_inliers:
            return Candidate(0, 0, rejected="inliers")
        qi, mi = ratio_matches(q, map_desc, map_sq, cfg.ratio)
        t2 = time.perf_counter()
        self.time_s["match"] += t2 - t1
        if len(qi) < cfg.min_inliers:
            return Candidate(len(qi), 0, rejected="inliers")
        return self._solve(kp[qi, :2], pts_local[mi], check)

    def _solve(self, xy_px: np.ndarray, pts_local: np.ndarray, check) -> Candidate:
        """PnP of 2D-3D correspondences (keypoints in COLMAP's pixels, map points pack-local)
        and the checks every accepted pose passes."""
        import pycolmap

        cfg = self.config
        t2 = time.perf_counter()
        ans = pycolmap.estimate_and_refine_absolute_pose(xy_px, pts_local, self._camera, self._est, self._ref)
        if ans is None:
            self.time_s["pose"] += time.perf_counter() - t2
            return Candidate(len(xy_px), 0, rejected="inliers")
        inliers = int(ans["num_inliers"])
        cfw = ans["cam_from_world"]
        centre = np.asarray(cfw.inverse().translation, float) + self.pack.origin_m
        mask = np.asarray(ans["inlier_mask"], bool).reshape(-1)
        sigma = position_sigma_m(cfw.rotation.matrix(), np.asarray(cfw.translation, float), xy_px[mask],
                                 pts_local[mask], self.pack.camera.params)
        self.time_s["pose"] += time.perf_counter() - t2
        cand = Candidate(len(xy_px), inliers, centre, sigma, inlier_xy_px=xy_px[mask],
                         inlier_points_local=pts_local[mask], cam_from_world=cfw)
        if inliers < cfg.min_inliers or inliers < cfg.min_inlier_ratio * len(xy_px):
            cand.rejected = "inliers"
        elif not sigma <= cfg.max_position_sigma_m:
            cand.rejected = "uncertain"
        elif check is not None:
            cand.rejected = check(centre)
        return cand


def pack_query_scale(pack: MapPack) -> float:
    """The query scale whose SIFT matches the pack's: OpenCV's SIFT doubles the image first
    (COLMAP's first octave -1), so a map built from first octave o wants the query at 2^-(o+1).
    A pack that does not say is taken as COLMAP's default, -1."""
    sfm = (pack.manifest.get("build_settings") or {}).get("sfm") or {}
    octave = sfm.get("sift_first_octave", -1)
    return 2.0 ** -(int(octave) + 1) if isinstance(octave, int) and -1 <= octave <= 2 else 1.0


def to_grey(image_rgb: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(image_rgb), cv2.COLOR_RGB2GRAY)


def ratio_matches(query: np.ndarray, train: np.ndarray, train_sq: np.ndarray, ratio: float,
                  block: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """(query indices, train indices) of the query rows whose nearest train row (L2) is closer
    than ``ratio`` times the second nearest: a brute-force 2-NN as one matrix product per block
    of queries (~5x faster than OpenCV's BFMatcher.knnMatch with its per-match Python objects)."""
    if len(train) < 2 or not len(query):
        return np.zeros(0, int), np.zeros(0, int)
    qi, mi = [], []
    for a in range(0, len(query), block):
        q = query[a:a + block]
        d2 = train_sq[None, :] - 2.0 * (q @ train.T)  # + |q|^2, the same along a row
        rows = np.arange(len(q))
        first = d2.argmin(axis=1)
        qsq = (q ** 2).sum(axis=1)
        best = np.maximum(d2[rows, first] + qsq, 0.0)
        d2[rows, first] = np.inf
        second = np.maximum(d2.min(axis=1) + qsq, 0.0)
        keep = best < ratio ** 2 * second
        qi.append(a + rows[keep])
        mi.append(first[keep])
    return np.concatenate(qi), np.concatenate(mi)


def position_sigma_m(rot_cw: np.ndarray, t_cw: np.ndarray, pts2d_px: np.ndarray, pts3d_m: np.ndarray,
                     params: Sequence[float]) -> float:
    """1-sigma of the camera centre along its worst axis, from the Gauss-Newton normal matrix of
    the inliers' reprojection (pose as a rotation increment and the centre), scaled by their
    residual (at least 0.5 px: SIFT keypoints are not better than that)."""
    fx, fy, cx, cy = params
    xc = pts3d_m @ rot_cw.T + t_cw
    z = xc[:, 2]
    if len(z) < 4 or np.any(z <= 0):
        return math.inf
    u = np.stack([fx * xc[:, 0] / z + cx, fy * xc[:, 1] / z + cy], 1)
    res = u - pts2d_px
    dof = max(2 * len(z) - 6, 1)
    s2 = max(float((res ** 2).sum()) / dof, 0.25)
    dproj = np.zeros((len(z), 2, 3))
    dproj[:, 0, 0], dproj[:, 0, 2] = fx / z, -fx * xc[:, 0] / z ** 2
    dproj[:, 1, 1], dproj[:, 1, 2] = fy / z, -fy * xc[:, 1] / z ** 2
    # x_cam = exp(w) R (X - C): d/dw = -[x_cam]_x, d/dC = -R
    skew = np.zeros((len(z), 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -xc[:, 2], xc[:, 1], -xc[:, 0]
    skew -= np.transpose(skew, (0, 2, 1))
    jac = np.concatenate([dproj @ -skew, dproj @ -rot_cw], axis=2).reshape(-1, 6)
    try:
        cov = s2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return math.inf
    eig = np.linalg.eigvalsh(cov[3:, 3:])
    return float(math.sqrt(max(eig[-1], 0.0)))


class MotionCheck:
    """Whether a pose fits the drive: the poses accepted within ``track_max_age_s`` (a constant
    velocity fitted to them, extrapolated to the frame) and the drive's GNSS where it is good."""

    def __init__(self, stamps_s: np.ndarray, fixes: Sequence[GnssFix], config: RelocConfig):
        from geoloc_studio.mapping.gnss_time import fixes_at

        self.config = config
        self.stamps_s = np.asarray(stamps_s, float)
        self.fix = fixes_at(self.stamps_s, fixes, offset_s=config.gnss_time_offset_s)
        self.track: list[tuple[float, np.ndarray]] = []

    def accept(self, stamp_s: float, centre_m: np.ndarray) -> None:
        self.track.append((stamp_s, np.asarray(centre_m, float)))

    def expected(self, stamp_s: float) -> tuple[np.ndarray, float] | None:
        """(expected centre, tolerance m) at ``stamp_s`` from the recent accepted poses, or None."""
        cfg = self.config
        recent = [(t, c) for t, c in self.track[-8:] if abs(stamp_s - t) <= cfg.track_max_age_s]
        if not recent:
            return None
        t = np.array([r[0] for r in recent])
        c = np.array([r[1] for r in recent])
        dt = abs(stamp_s - t[-1])
        if len(recent) == 1 or t[-1] - t[0] <= 0:
            # one pose: only the speed bounds the distance
            return c[-1], 2 * cfg.pose_error_m + cfg.max_speed_m_s * dt
        span = t[-1] - t[0]
        a = np.polyfit(t - t[-1], c, 1)  # (2, 3): velocity, position at the last stamp
        pred = a[1] + a[0] * (stamp_s - t[-1])
        # the new pose's error, the fitted position's, the velocity's (two poses span apart), the acceleration
        tol = 2 * cfg.pose_error_m + 2 * cfg.pose_error_m * dt / span + 0.5 * cfg.max_accel_m_s2 * dt ** 2
        return pred, tol

    def __call__(self, i: int, centre_m: np.ndarray) -> str:
        """"" when frame ``i``'s pose ``centre_m`` fits, else the check it fails."""
        cfg, fix = self.config, self.fix
        exp = self.expected(float(self.stamps_s[i]))
        if exp is not None and np.linalg.norm(centre_m - exp[0]) > exp[1]:
            return "motion"
        sig = float(fix.sigma_h_m[i])
        good = fix.valid[i] and not fix.flagged[i] and sig <= cfg.gnss_gate_max_sigma_h_m
        if good and np.linalg.norm(centre_m[:2] - fix.xyz_m[i, :2]) > cfg.gnss_gate_sigmas * sig + cfg.pose_error_m:
            return "gnss"
        return ""


def reference_positions(stamps_s: np.ndarray, reference: np.ndarray | None, max_gap_s: float = 0.5) -> np.ndarray:
    """Reference positions (n,3) interpolated at ``stamps_s`` from rows (stamp_s, x, y, z); NaN
    where the reference does not cover a stamp."""
    out = np.full((len(stamps_s), 3), np.nan)
    if reference is None or len(reference) < 2:
        return out
    ref = reference[np.argsort(reference[:, 0])]
    t = np.asarray(stamps_s, float)
    idx = np.searchsorted(ref[:, 0], t)
    inside = (idx > 0) & (idx < len(ref))
    gap = np.full(len(t), np.inf)
    gap[inside] = ref[idx[inside], 0] - ref[idx[inside] - 1, 0]
    ok = inside & (gap <= max_gap_s)
    ok |= np.isin(t, ref[:, 0])
    for c in range(3):
        out[ok, c] = np.interp(t[ok], ref[:, 0], ref[:, c + 1])
    return out


def relocalise_frames(
    pack: MapPack,
    frames: Sequence[Frame],
    fixes: Sequence[GnssFix] = (),
    reference: np.ndarray | None = None,
    config: RelocConfig = RelocConfig(),
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
) -> tuple[list[FrameResult], RelocSummary]:
    """Relocalise every frame against the tiles near a position prior.

    The prior is whichever gives the tighter search: the last successful pose (the radius
    grows with ``max_speed_m_s`` times its age) or the GNSS fix nearest in time that has a
    position (the radius grows with three times its reported sigma). No-fix epochs and
    fixes without a covariance are never priors; without any prior the whole pack is searched.
    A frame the near tiles do not place is tried again against those within
    ``wide_search_radius_m``. A pose is accepted only when it passes :class:`MotionCheck`
    (besides the inlier and uncertainty checks); a rejected frame is not relocalised. With
    ``track_every`` > 1, frames between SIFT placements are first tried by tracking the last
    accepted frame's inliers (:meth:`Relocaliser.track`); each result says how it was placed.
    ``reference`` rows are (stamp_s, x_m, y_m, z_m) of the true camera centre (ground truth or
    an RTK track); errors are NaN without it.
    """
    loc = Relocaliser(pack, config)
    motion = MotionCheck(np.array([f.stamp_s for f in frames], float), fixes, config)
    valid = [f for f in fixes if f.status >= 0 and math.isfinite(f.x_m) and math.isfinite(f.y_m)]
    fix_t = np.array([f.stamp_s for f in valid], float)
    fix_xy = np.array([[f.x_m, f.y_m] for f in valid], float).reshape(-1, 2)
    fix_sig = np.array([f.sigma_h_m if math.isfinite(f.sigma_h_m) else math.inf for f in valid], float)
    ref = reference_positions(np.array([f.stamp_s for f in frames], float), reference)
    results: list[FrameResult] = []
    last_ok: tuple[float, np.ndarray] | None = None
    decode_s = 0.0
    # what tracking follows: the last accepted frame's grey image, its pose and inliers, and how
    # many frames it is from the last SIFT placement
    track: tuple[np.ndarray, Candidate, int] | None = None
    for i, frame in enumerate(frames):
        check_cancel(cancel, "relocalisation")
        prior, radius = prior_for(frame.stamp_s, last_ok, fix_t, fix_xy, fix_sig, config)
        t0 = time.perf_counter()
        image = frame.rgb()
        grey = to_grey(image)
        decode_s += time.perf_counter() - t0
        check = (lambda c, i=i: motion(i, c)) if config.check_motion else None
        cand = None
        if (track is not None and track[2] + 1 < config.track_every and last_ok is not None
                and frame.stamp_s - last_ok[0] <= config.track_max_gap_s):
            expected = motion.expected(frame.stamp_s)
            tracked = loc.track(track[0], track[1], grey, expected[0] if expected else None, check)
            if tracked.ok and tracked.inliers >= config.track_min_inliers:
                cand = tracked
        if cand is None:
            cand = loc.locate(image, prior, radius, config.wide_search_radius_m, check=check, grey=grey)
        ms = (time.perf_counter() - t0) * 1000.0
        r = FrameResult(frame.stamp_s, cand.ok, cand.matches, cand.inliers, ms=ms, sigma_m=cand.sigma_m,
                        rejected=cand.rejected if cand.centre_m is not None else "",
                        placed_by=cand.placed_by if cand.ok else "")
        if cand.ok:
            r.x_m, r.y_m, r.z_m = (float(v) for v in cand.centre_m)
            last_ok = (frame.stamp_s, cand.centre_m)
            motion.accept(frame.stamp_s, cand.centre_m)
            # chained: tracking from the last SIFT frame instead lost most keypoints two frames on
            # (4 m at 8 m/s) for the same median error
            track = (grey, cand, track[2] + 1 if cand.placed_by == "tracked" and track else 0)
            if np.all(np.isfinite(ref[i])):
                r.error_m = float(np.linalg.norm(cand.centre_m - ref[i]))
                r.error_h_m = float(np.linalg.norm(cand.centre_m[:2] - ref[i][:2]))
        results.append(r)
        state = f"ok ({cand.placed_by})" if cand.ok else (f"rejected ({cand.rejected})" if r.rejected else "lost")
        report(progress, (i + 1) / len(frames), f"frame {i + 1}/{len(frames)}: {state} ({cand.inliers} inliers)")
    steps = {"decode": decode_s, **loc.time_s}
    return results, summarise(results, ref, {k: 1000.0 * v / max(len(frames), 1) for k, v in steps.items()})


def prior_for(stamp_s: float, last_ok: tuple[float, np.ndarray] | None, fix_t: np.ndarray, fix_xy: np.ndarray,
              fix_sigma_h_m: np.ndarray, config: RelocConfig) -> tuple[np.ndarray | None, float]:
    """(prior xy or None, search radius) for a frame at ``stamp_s`` (see :func:`relocalise_frames`)."""
    best: tuple[np.ndarray | None, float] = (None, math.inf)
    if last_ok is not None:
        best = (last_ok[1][:2], config.search_radius_m + config.max_speed_m_s * abs(stamp_s - last_ok[0]))
    if len(fix_t):
        j = int(np.argmin(np.abs(fix_t - stamp_s)))
        r = config.search_radius_m + 3.0 * fix_sigma_h_m[j] + config.max_speed_m_s * abs(fix_t[j] - stamp_s)
        if r < best[1]:
            best = (fix_xy[j], r)
    if best[0] is None or best[1] > config.max_search_radius_m:
        return None, math.inf
    return best


def summarise(results: list[FrameResult], ref: np.ndarray, ms_by_step: dict | None = None) -> RelocSummary:
    n = len(results)
    ok = [r for r in results if r.success]
    err = np.array([r.error_m for r in ok if math.isfinite(r.error_m)])
    err_h = np.array([r.error_h_m for r in ok if math.isfinite(r.error_h_m)])
    return RelocSummary(
        frames=n,
        succeeded=len(ok),
        success_rate=len(ok) / n if n else 0.0,
        median_error_m=float(np.median(err)) if len(err) else math.nan,
        p95_error_m=float(np.percentile(err, 95)) if len(err) else math.nan,
        median_error_h_m=float(np.median(err_h)) if len(err_h) else math.nan,
        mean_ms=float(np.mean([r.ms for r in results])) if n else math.nan,
        with_reference=int(np.all(np.isfinite(ref), axis=1).sum()),
        rejected={k: sum(r.rejected == k for r in results) for k in sorted({r.rejected for r in results} - {""})},
        ms_by_step=ms_by_step or {},
        placed_by={k: sum(r.placed_by == k for r in ok) for k in sorted({r.placed_by for r in ok})},
    )


def drive_frames_in_window(frames: Sequence[Frame], fixes: Sequence[GnssFix], route_xy_m: np.ndarray,
                           route_chainage_m: np.ndarray, window_m: tuple[float, float],
                           config=None) -> list[Frame]:
    """The frames the build's placement (:func:`~geoloc_studio.mapping.keyframes.place_drive_frames`,
    ``config`` a KeyframeConfig) puts in ``window_m``, in time order."""
    from geoloc_studio.mapping.keyframes import KeyframeConfig, place_drive_frames

    if not frames:
        return []
    stamps = np.array([f.stamp_s for f in frames])
    chain, _, _ = place_drive_frames(stamps, fixes, route_xy_m, route_chainage_m, config or KeyframeConfig())
    order = np.argsort(stamps, kind="stable")
    return [frames[i] for i in order if window_m[0] <= chain[i] <= window_m[1]]


def project_inputs(project, segment_id: str, drive: str, reference_csv: str | None = None, every: int = 1,
                   geoid_height_m: float | None = None):
    """What :func:`relocalise_project` relocalises: (pack folder, pack, the drive's frames in the
    segment's window (every ``every``-th), its fixes, the reference rows or None, the reference
    path, the window, the GNSS time offset)."""
    from geoloc_studio.errors import InputError
    from geoloc_studio.mapping.jobs import build_inputs, pack_path_for
    from geoloc_studio.mapping.keyframes import KeyframeConfig
    from geoloc_studio.mapping.source import read_reference

    inputs = build_inputs(project, segment_id, drive, geoid_height_m)
    pack_dir = pack_path_for(project, segment_id)
    pack = MapPack.open(pack_dir)
    frames, fixes, camera = inputs.load_drive()
    if camera != pack.camera:
        raise InputError(f"{project.resolve(project.model.drive(drive).path)}: camera {camera} differs from the map "
                         f"pack's {pack.camera}")
    window = inputs.window_m
    placement = KeyframeConfig(gnss_time_offset_s=project.model.mapping.gnss_time_offset_s)
    chosen = drive_frames_in_window(frames, fixes, inputs.route_xy_m, inputs.route_chainage_m, window,
                                    placement)[::max(every, 1)]
    if not chosen:
        raise InputError(f"drive '{drive}' has no frames in chainage {window[0]:.0f}-{window[1]:.0f} m of {segment_id}")
    drive_path = project.resolve(project.model.drive(drive).path)
    ref_path = Path(reference_csv) if reference_csv else drive_path.with_suffix(".gt.csv")
    reference = read_reference(ref_path) if (reference_csv or ref_path.exists()) else None
    return pack_dir, pack, chosen, fixes, reference, ref_path, window, placement.gnss_time_offset_s


def relocalise_project(project, segment_id: str, drive: str, reference_csv: str | None = None, every: int = 1,
                       geoid_height_m: float | None = None, config: RelocConfig = RelocConfig(),
                       progress: Progress | None = None, cancel: threading.Event | None = None, save: bool = True) -> dict:
    """Relocalise the frames of a project drive inside a segment (plus margin) against the
    segment's map pack. The reference is ``reference_csv`` or, when present, the drive's
    ``<stem>.gt.csv`` beside it. Returns {"frames": [...], "summary": {...}, ...} (strict JSON
    values: NaN is None) and, with ``save``, keeps it at :func:`run_path`."""
    pack_dir, pack, chosen, fixes, reference, ref_path, window, offset_s = project_inputs(
        project, segment_id, drive, reference_csv, every, geoid_height_m)
    config = dataclasses.replace(config, gnss_time_offset_s=offset_s)
    results, summary = relocalise_frames(pack, chosen, fixes, reference, config, progress, cancel)
    run = {
        "segment": segment_id, "drive": drive, "map_pack": project.relative(pack_dir),
        "map_pack_manifest_sha256": sha256_file(pack_dir / "manifest.json"),
        "reference": project.relative(ref_path) if reference is not None else None,
        "compared_against": compared_against(project.relative(ref_path) if reference is not None else None,
                                             bool(reference_csv)),
        "map_uncertainty": map_uncertainty_at(pack, results),
        "created_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "every": max(every, 1),
        "window_m": list(window), "summary": summary.to_dict(), "frames": [asdict(r) for r in results],
    }
    if save:
        save_run(project, run)
    return json_safe(run)


def compared_against(reference: str | None, given: bool) -> str:
    """What the errors of a run measure, in words for the user."""
    if reference is None:
        return ("accuracy unknown: no reference trajectory (a <drive>.gt.csv beside the drive or --reference); "
                "the success rate says only that frames matched the map")
    kind = "the reference trajectory given" if given else "the drive's ground truth"
    return (f"camera centres from {reference} ({kind}); the error includes the map's own error "
            "(its georeferencing uncertainty below), not only the relocalisation's")


def map_uncertainty_at(pack: MapPack, results: Sequence[FrameResult]) -> dict | None:
    """The map's 1-sigma along / across (median over the relocalised frames, from the keyframe
    nearest each pose) and the share of those frames where the map's along-track position rests
    on SfM alone: the bound on what relocalising against this map can be worth."""
    kf = pack.keyframes()
    sig, sfm = kf["sigma_m"], kf["along_sfm_only"]
    pos = np.array([[r.x_m, r.y_m] for r in results if r.success]).reshape(-1, 2)
    if not len(pos) or not len(kf["names"]) or not np.isfinite(sig).any():
        return None
    near = np.argmin(np.linalg.norm(pos[:, None, :] - kf["centres_m"][None, :, :2], axis=2), axis=1)
    return {"sigma_along_m_median": float(np.nanmedian(sig[near, 0])),
            "sigma_across_m_median": float(np.nanmedian(sig[near, 1])),
            "along_sfm_only_share": float(np.mean(sfm[near])),
            "along_backed_by_share": {b: float(np.mean(np.asarray(kf["along_backed_by"])[near] == b))
                                      for b in sorted(set(kf["along_backed_by"])) if b}}


RUNS_DIR = Path("qa") / "relocalise"


def run_path(project, segment_id: str, drive: str) -> Path:
    """Where the last relocalisation of ``drive`` against ``segment_id``'s pack is kept: the
    viewer and the QA report read it instead of relocalising again (minutes of SIFT)."""
    from geoloc_studio.fsutil import inside
    from geoloc_studio.mapping.jobs import _names
    from geoloc_studio.project.model import check_name

    _names(segment_id, drive, check_name)
    return inside(project.root, *RUNS_DIR.parts, f"{segment_id}--{drive}.json")


def save_run(project, run: dict) -> Path:
    from geoloc_studio.fsutil import atomic_write_text

    path = run_path(project, run["segment"], run["drive"])
    atomic_write_text(path, json.dumps(json_safe(run), indent=1, allow_nan=False) + "\n")
    return path


def load_run(project, segment_id: str, drive: str) -> dict | None:
    """The saved run, or None when there is none. A run whose pack has been rebuilt since is
    returned with ``"stale": True`` (its poses describe another map)."""
    from geoloc_studio.errors import InputError

    path = run_path(project, segment_id, drive)
    if not path.is_file():
        return None
    try:
        run = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: relocalisation result unreadable ({exc})", path) from exc
    if not isinstance(run, dict) or not isinstance(run.get("frames"), list) or not isinstance(run.get("summary"), dict):
        raise InputError(f"{path}: not a relocalisation result (no 'frames' list or 'summary')", path)
    from geoloc_studio.mapping.jobs import pack_path_for

    manifest = pack_path_for(project, segment_id) / "manifest.json"
    try:
        current = sha256_file(manifest)
    except OSError:
        current = None
    run["stale"] = current != run.get("map_pack_manifest_sha256")
    return run


def saved_runs(project, segment_id: str) -> list[dict]:
    """Every saved run against ``segment_id``'s pack, newest first."""
    folder = project.root / RUNS_DIR
    runs = [load_run(project, segment_id, p.name.removesuffix(".json").split("--", 1)[1])
            for p in folder.glob(f"{segment_id}--*.json")] if folder.is_dir() else []
    return sorted((r for r in runs if r is not None), key=lambda r: r.get("created_utc", ""), reverse=True)


def json_safe(v):
    """NaN -> None, numpy scalars -> Python: strict JSON."""
    if isinstance(v, dict):
        return {k: json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_safe(x) for x in v]
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
