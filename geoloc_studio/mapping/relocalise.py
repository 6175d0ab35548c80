"""Relocalisation of query frames against a map pack: SIFT -> matches against the descriptors
of the tiles near a position prior -> pycolmap LO-RANSAC PnP + refinement -> pose in the
project CRS, with its error against a reference trajectory where one exists.
"""

from __future__ import annotations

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
from geoloc_studio.mapping.frames import Frame, GnssFix
from geoloc_studio.mapping.mappack import MapPack
from geoloc_studio.progress import Progress, check_cancel, report


@dataclass(frozen=True)
class RelocConfig:
    search_radius_m: float = 35.0
    ratio: float = 0.85  # Lowe ratio test on the PCA-compressed descriptors
    max_num_features: int = 4000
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

    def to_dict(self) -> dict:
        return asdict(self)


class Relocaliser:
    """Relocalises single frames against one map pack (tiles cached across frames)."""

    def __init__(self, pack: MapPack, config: RelocConfig = RelocConfig()):
        import pycolmap

        self.pack = pack
        self.config = config
        opts = pycolmap.FeatureExtractionOptions(num_threads=config.num_threads, use_gpu=False)
        opts.sift.max_num_features = config.max_num_features
        self._extractor = pycolmap.FeatureExtractor.create(opts, pycolmap.Device.cpu)
        cam = pack.camera
        self._camera = pycolmap.Camera(model="PINHOLE", width=cam.width_px, height=cam.height_px, params=cam.params)
        self._est = pycolmap.AbsolutePoseEstimationOptions()
        self._est.ransac.max_error = config.ransac_max_error_px
        self._est.ransac.random_seed = config.seed
        self._ref = pycolmap.AbsolutePoseRefinementOptions()
        self._tiles: dict[tuple[str, ...], tuple] = {}  # the last two tile sets (near and wide)

    def _map_near(self, prior_xy_m: np.ndarray | None, radius_m: float):
        names = tuple(sorted(self.pack.tiles_near(prior_xy_m, radius_m)))
        if not names:
            names = tuple(sorted(t["name"] for t in self.pack.tiles))
        if names not in self._tiles:
            import cv2

            data = self.pack.load(list(names))
            matcher = cv2.BFMatcher(cv2.NORM_L2)
            while len(self._tiles) >= 2:
                del self._tiles[next(iter(self._tiles))]
            self._tiles[names] = (data.points_m - self.pack.origin_m, self.pack.codec.decode(data.descriptors), matcher)
        return self._tiles[names]

    def locate(self, image_rgb: np.ndarray, prior_xy_m: np.ndarray | None, radius_m: float | None = None,
               retry_radius_m: float | None = None) -> tuple[bool, int, int, np.ndarray | None]:
        """(success, matches, inliers, camera centre in the project CRS or None) for one image,
        matched against the tiles within ``radius_m`` (default ``search_radius_m``) of the prior;
        if that fails and ``retry_radius_m`` is larger, against the tiles within it."""
        import cv2

        grey = cv2.cvtColor(np.ascontiguousarray(image_rgb), cv2.COLOR_RGB2GRAY)
        kp, desc = self._extractor.extract_from_uint8_array(grey)
        kp = np.array([(k.x, k.y) for k in kp], np.float64).reshape(-1, 2)
        if len(kp) < self.config.min_inliers:
            return False, 0, 0, None
        q = self.pack.codec.project(np.asarray(desc.data, np.uint8)).astype(np.float32)
        radius = radius_m or self.config.search_radius_m
        result = self._pose(kp, q, prior_xy_m, radius)
        if not result[0] and prior_xy_m is not None and retry_radius_m is not None and retry_radius_m > radius:
            result = self._pose(kp, q, prior_xy_m, retry_radius_m)
        return result

    def _pose(self, kp: np.ndarray, q: np.ndarray, prior_xy_m: np.ndarray | None,
              radius_m: float) -> tuple[bool, int, int, np.ndarray | None]:
        import pycolmap

        pts_local, map_desc, matcher = self._map_near(prior_xy_m, radius_m)
        if len(pts_local) < self.config.min_inliers:
            return False, 0, 0, None
        knn = matcher.knnMatch(q, map_desc, k=2)
        pairs = [(m[0].queryIdx, m[0].trainIdx) for m in knn
                 if len(m) == 2 and m[0].distance < self.config.ratio * m[1].distance]
        if len(pairs) < self.config.min_inliers:
            return False, len(pairs), 0, None
        qi, mi = np.array(pairs).T
        ans = pycolmap.estimate_and_refine_absolute_pose(kp[qi, :2], pts_local[mi], self._camera, self._est, self._ref)
        if ans is None:
            return False, len(pairs), 0, None
        inliers = int(ans["num_inliers"])
        ok = inliers >= self.config.min_inliers and inliers >= self.config.min_inlier_ratio * len(pairs)
        centre = np.asarray(ans["cam_from_world"].inverse().translation, float) + self.pack.origin_m
        return ok, len(pairs), inliers, centre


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
    ``wide_search_radius_m``.
    ``reference`` rows are (stamp_s, x_m, y_m, z_m) of the true camera centre (ground truth or
    an RTK track); errors are NaN without it.
    """
    loc = Relocaliser(pack, config)
    valid = [f for f in fixes if f.status >= 0 and math.isfinite(f.x_m) and math.isfinite(f.y_m)]
    fix_t = np.array([f.stamp_s for f in valid], float)
    fix_xy = np.array([[f.x_m, f.y_m] for f in valid], float).reshape(-1, 2)
    fix_sig = np.array([f.sigma_h_m if math.isfinite(f.sigma_h_m) else math.inf for f in valid], float)
    ref = reference_positions(np.array([f.stamp_s for f in frames], float), reference)
    results: list[FrameResult] = []
    last_ok: tuple[float, np.ndarray] | None = None
    for i, frame in enumerate(frames):
        check_cancel(cancel, "relocalisation")
        prior, radius = prior_for(frame.stamp_s, last_ok, fix_t, fix_xy, fix_sig, config)
        t0 = time.perf_counter()
        ok, n_match, n_inl, centre = loc.locate(frame.rgb(), prior, radius, config.wide_search_radius_m)
        ms = (time.perf_counter() - t0) * 1000.0
        r = FrameResult(frame.stamp_s, ok, n_match, n_inl, ms=ms)
        if ok and centre is not None:
            r.x_m, r.y_m, r.z_m = (float(v) for v in centre)
            last_ok = (frame.stamp_s, centre)
            if np.all(np.isfinite(ref[i])):
                r.error_m = float(np.linalg.norm(centre - ref[i]))
                r.error_h_m = float(np.linalg.norm(centre[:2] - ref[i][:2]))
        results.append(r)
        report(progress, (i + 1) / len(frames), f"frame {i + 1}/{len(frames)}: {'ok' if ok else 'lost'} ({n_inl} inliers)")
    return results, summarise(results, ref)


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


def summarise(results: list[FrameResult], ref: np.ndarray) -> RelocSummary:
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


def relocalise_project(project, segment_id: str, drive: str, reference_csv: str | None = None, every: int = 1,
                       geoid_height_m: float | None = None, config: RelocConfig = RelocConfig(),
                       progress: Progress | None = None, cancel: threading.Event | None = None, save: bool = True) -> dict:
    """Relocalise the frames of a project drive inside a segment (plus margin) against the
    segment's map pack. The reference is ``reference_csv`` or, when present, the drive's
    ``<stem>.gt.csv`` beside it. Returns {"frames": [...], "summary": {...}, ...} (strict JSON
    values: NaN is None) and, with ``save``, keeps it at :func:`run_path`."""
    from geoloc_studio.errors import InputError
    from geoloc_studio.mapping.jobs import build_inputs, pack_path_for
    from geoloc_studio.mapping.source import read_reference

    inputs = build_inputs(project, segment_id, drive, geoid_height_m)
    pack_dir = pack_path_for(project, segment_id)
    pack = MapPack.open(pack_dir)
    frames, fixes, camera = inputs.load_drive()
    if camera != pack.camera:
        raise InputError(f"{project.resolve(project.model.drive(drive).path)}: camera {camera} differs from the map "
                         f"pack's {pack.camera}")
    window = inputs.window_m
    from geoloc_studio.mapping.keyframes import KeyframeConfig

    placement = KeyframeConfig(gnss_time_offset_s=project.model.mapping.gnss_time_offset_s)
    chosen = drive_frames_in_window(frames, fixes, inputs.route_xy_m, inputs.route_chainage_m, window,
                                    placement)[::max(every, 1)]
    if not chosen:
        raise InputError(f"drive '{drive}' has no frames in chainage {window[0]:.0f}-{window[1]:.0f} m of {segment_id}")
    drive_path = project.resolve(project.model.drive(drive).path)
    ref_path = Path(reference_csv) if reference_csv else drive_path.with_suffix(".gt.csv")
    reference = read_reference(ref_path) if (reference_csv or ref_path.exists()) else None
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
            "along_sfm_only_share": float(np.mean(sfm[near]))}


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
