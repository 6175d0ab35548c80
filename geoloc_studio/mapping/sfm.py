"""Structure from motion with pycolmap on the CPU: SIFT extraction, sequential matching,
incremental mapping, then an export of the largest model as plain arrays.

Each of the three steps has its own marker (``sfm_extract``, ``sfm_match``, ``sfm_map``) so a
rerun after a crash or cancel resumes at the first unfinished one. Forward driving motion needs
the initial-pair thresholds relaxed (``init_min_tri_angle`` 4 deg, ``init_max_forward_motion``
1.0); the intrinsics come from the drive's CameraInfo and stay fixed.
"""

from __future__ import annotations

import io
import shutil
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from geoloc_studio.errors import CancelledError, GeolocError
from geoloc_studio.fsutil import atomic_write_bytes, atomic_write_text, replace_folder
from geoloc_studio.mapping.frames import Camera
from geoloc_studio.mapping.stages import is_done, mark_done, read_marker
from geoloc_studio.progress import Progress, check_cancel, report

STAGE = "sfm"


class SfmError(GeolocError):
    """Structure from motion could not build a usable model."""


@dataclass(frozen=True)
class SfmConfig:
    max_num_features: int = 4000
    num_threads: int = 2
    # "colmap-pool": COLMAP's SIFT, one extractor per process in num_threads processes (pycolmap
    # holds the GIL while it extracts), written to the database in name order (deterministic on
    # any number of them); "opencv": OpenCV's
    # SIFT as COLMAP's bytes (features.opencv_sift), the same way: its SIFT 3.5x faster (seg-002's
    # build 1.34x), but fewer verified matches at the narrow canyon's weak stretch broke that
    # model in three, which failed to georeference (docs/mapping.md, session 9); "colmap":
    # pycolmap's extract_features, on one thread when deterministic (it numbers the images in
    # the order their extraction finishes; the previous default)
    extractor: str = "colmap-pool"
    # COLMAP's SIFT octave to start from: -1 (COLMAP's default) doubles the image first, 4x the
    # pixels, for keypoints finer than the image's own pixels; 0 starts at the image as it is
    # (OpenCV's extractor: the image halved before its always-doubling SIFT). 0 builds 1.7-2.9x
    # faster, but relocalised 2 QA frames fewer at both canyons' far ends and bent the model of a
    # narrow canyon (keyframes 1.27 m off the truth; docs/mapping.md, session 7; with more
    # keypoints too, session 8), so -1 stays the default.
    sift_first_octave: int = -1
    # COLMAP's SIFT detector (OpenCV's the same, its contrast threshold = peak x scales): scales
    # per octave (3), the DoG peak threshold (0.02 / 3) and the edge threshold (10). At octave 0,
    # 6 scales, 0.001 and 20 find 1.6-1.7x the keypoints on the canyons (~1000 a keyframe) for
    # 0.45x octave -1's SIFT, but did not hold the models straight (the narrow canyon bent 3-4 m
    # under 2 of 3 seeds, a wide one 8 m) and on the textured sample street gave 1929 keypoints
    # at 0.87x octave -1's SIFT: an option, not the default (docs/mapping.md, session 8)
    sift_octave_resolution: int = 3
    sift_peak_threshold: float = 0.02 / 3
    sift_edge_threshold: float = 10.0
    # "travel": the pairs of keyframes within pair_window_m of travel (their chainage, from GNSS or
    # image motion), matched and verified by COLMAP in num_threads processes of one thread each; "sequential":
    # COLMAP's match_sequential (each keyframe with its next ``overlap``), on one thread when
    # deterministic (the previous default)
    matcher: str = "travel"
    pair_window_m: float = 7.5  # = overlap 10 at 0.75 m, 5 at 1.5 m (min_pair_neighbours then reach 15 m)
    # ... and always the next this many keyframes (as COLMAP's sequential overlap 10): with only
    # the 7.5 m, keyframes 1.2 m apart got 6 neighbours and the small canyon (tests/test_mapping_priors.py)
    # came out too deformed to georeference; 8 or 7 (0.80x / 0.71x seg-002's pairs) left the narrow
    # canyon's keyframes 0.104 m off the truth (8) or its QA median at 0.101 m under a seed (7), and 7
    # the 160 m canyon's QA p95 at 0.289 m (docs/mapping.md, session 10)
    min_pair_neighbours: int = 10
    match_ratio: float = 0.8  # the ratio test (COLMAP's max_ratio)
    overlap: int = 10
    # pairs 2^k keyframes apart (up to 380 m on a straight drive) match nothing there: 27 % of the
    # pairs of a 370-keyframe segment (5029 -> 3665) for no registered keyframe
    quadratic_overlap: bool = False
    init_min_tri_angle_deg: float = 4.0
    init_max_forward_motion: float = 1.0
    min_registered_share: float = 0.6  # fewer keyframes in the largest model: the build fails
    seed: int = 0  # every RANSAC (two-view verification, registration) and the mapper draw from it
    # The same inputs give the same model: the mapper on one thread (with 2, bundle adjustment and
    # registration differ run to run even with every seed fixed); COLMAP's own SIFT and matching
    # on one thread too (see extractor, matcher)
    deterministic: bool = True
    # The incremental mapper's bundle adjustments (COLMAP's defaults in brackets). Its global BA
    # runs when the model has grown by this factor (1.1, frames and points alike), on every point or
    # (True) only those that add coverage (COLMAP 3.12+; all), at most this many iterations (-1: COLMAP's own)
    # and rounds of re-triangulation (5); its local BA over this many images (6), at most this
    # many iterations (-1) and rounds (2). Session 5's faster settings (1.5, redundant points
    # skipped, 20 / 10 iterations, 1 / 1 rounds: 2.2-2.6x less mapping CPU on three scenes) mapped
    # the narrow canyon straight only by the seed's luck: under SfmConfig.seed 1 / 2 its keyframes
    # were 0.184 / 1.936 m off the truth (seed 0: 0.031). COLMAP's own mapper settings map it
    # straight under seeds 0, 1, 2 (0.031 / 0.033 / 0.032 m) for ~1.6x the CPU after matching;
    # ratio 1.1 alone or with 5 / 2 rounds still bent seed 1 (1.37 / 1.17 m).
    # The GNSS-prior and final BAs keep their caps: session 4's 100 / 50 iterations added no
    # accuracy (docs/mapping.md, session 8: the default's back end is seed-robust)
    ba_global_ratio: float = 1.1
    ba_global_ignore_redundant_points: bool = False
    ba_global_max_iterations: int = -1
    ba_global_max_refinements: int = 5
    ba_local_num_images: int = 6
    ba_local_max_iterations: int = -1
    ba_local_max_refinements: int = 2
    # The two iteration caps above, when set (>= 0), bind only where the keyframes have at least this many SIFT
    # keypoints (their median): with fewer (first octave 0: 560-730) each iteration is cheap and
    # a capped BA left the 160 m canyon's model bent (keyframes 2.58 m off the truth); uncapped
    # it mapped straight for about the capped one's CPU (docs/mapping.md, session 7)
    ba_caps_min_keypoints: int = 1000
    # COLMAP's floor of PnP inliers for registering a keyframe (its own is 30). Keyframes 1.5 m
    # apart see fewer points of the model (those in >= 3 keyframes): the narrow canyon's keyframe
    # 79 of 108 had 20-25, so at 30 the model broke in two there (79 + 25 keyframes) and the
    # georeferencing failed (one end's RTK fixes in the largest model); at 20 all 108 register and
    # the keyframes are 0.059-0.067 m off the truth under seeds 0-2 (docs/mapping.md, session 9)
    abs_pose_min_num_inliers: int = 20
    # 0: one incremental mapper over every keyframe, on one thread. N > 0: more keyframes than
    # N + map_split_overlap are cut (COLMAP's hierarchical pipeline: a normalized cut of the match
    # graph) into clusters of at most N, each with up to map_split_overlap keyframes of its
    # neighbour across the cut; the clusters are mapped num_threads at a time, each on one thread
    # with the same settings and seed, and merged where their shared keyframes' reprojections agree.
    # At 90 the mapping took 0.49-0.73x the one mapper's seconds on two canyons with the same accuracy,
    # but seg-002's merge came out turned (keyframes 1.11 m off the truth): off by default
    # (docs/mapping.md, session 10)
    # ... and kept only where a similarity maps its keyframes onto their RTK-grade fixes (sigma_h <= 0.1 m)
    # within this (the one mapper's seg-002 model: 0.23 m; a merge bent at the seam: 9.9 m); otherwise,
    # or with fewer than 3 such fixes to check it by, the keyframes are mapped again in one piece
    map_split_max_keyframes: int = 0
    map_split_overlap: int = 20
    map_split_check_m: float = 1.0
    # A last bundle adjustment with every keyframe's GNSS position (read at its stamp) as a prior,
    # weighted by the fix's own reported covariance: RTK ends pull hard, 4 m float fixes barely.
    # Measured against the similarity + refinement alone in docs/mapping.md (a long canyon).
    pose_priors: bool = True
    prior_sigma_floor_m: float = 0.02  # keeps one over-confident fix from dominating
    # Cauchy loss on the prior residuals (COLMAP's chi2 95 % scale): a multipath fix whose error
    # exceeds its reported sigma stops pulling
    prior_robust_loss: bool = False
    # COLMAP's BA has no function tolerance (0): it runs to its cap; 100 took 3-10x as long for the same accuracy
    prior_max_iterations: int = 15


# SfmConfig's COLMAP SIFT detector settings (SiftExtractionOptions' names without the prefix)
SIFT_DETECTOR = ("sift_octave_resolution", "sift_peak_threshold", "sift_edge_threshold")


def sift_detector(config: SfmConfig) -> dict:
    """COLMAP's SiftExtractionOptions fields the config sets beyond the octave and the cap."""
    return {f.removeprefix("sift_"): getattr(config, f) for f in SIFT_DETECTOR}


def _watch(cancel: threading.Event | None, token, done: threading.Event, poll=None,
           poll_s: float = 3.0) -> threading.Thread | None:
    """Forward a threading.Event to a pycolmap CancellationToken while a step runs, and call
    ``poll()`` every ``poll_s`` (progress from what the step has written so far)."""
    if cancel is None and poll is None:
        return None

    def loop():
        last = time.monotonic()
        while not done.wait(0.2):
            if cancel is not None and cancel.is_set():
                token.cancel()
                return
            if poll is not None and time.monotonic() - last >= poll_s:
                last = time.monotonic()
                poll()

    th = threading.Thread(target=loop, daemon=True)
    th.start()
    return th


def _heartbeat(progress: Progress | None, at: float, label: str):
    """A poll for :func:`_watch`: says the step is alive and for how long it has run. (Counting the
    rows COLMAP has written would give a share, but reading its database while it writes made
    it lose a pair's matches under load: never touch the database during a step.)"""
    t0 = time.monotonic()

    def poll():
        report(progress, at, f"{label} ({time.monotonic() - t0:.0f} s)")
    return poll


def _run_cancellable(fn, cancel: threading.Event | None, what: str, poll=None, **kwargs):
    import pycolmap

    token = pycolmap.CancellationToken()
    done = threading.Event()
    th = _watch(cancel, token, done, poll)
    try:
        result = fn(cancellation_token=token, **kwargs)
    except InterruptedError as exc:  # pycolmap's answer to a cancelled token
        raise CancelledError(f"{what}: cancelled") from exc
    finally:
        done.set()
        if th is not None:
            th.join()
    check_cancel(cancel, what)
    return result


def run_sfm(
    workspace: Path,
    camera: Camera,
    key: str,
    config: SfmConfig = SfmConfig(),
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    antenna_above_camera_m: float = 0.0,
    on_mapping: Callable[[], None] | None = None,
) -> dict:
    """Build the SfM model of ``workspace/keyframes/*.jpg``; write ``sfm/export.npz``.

    The export holds image names, cam_from_world (k,3,4), points (n,3), colours, track lengths,
    mean reprojection errors and one mean SIFT descriptor (float32, COLMAP scale) per point.
    ``on_mapping`` is called as the incremental mapping starts: it keeps one core, the caller may
    use the other.
    """
    import pycolmap

    workspace = Path(workspace)
    images = workspace / "keyframes"
    out = workspace / "sfm"
    out.mkdir(exist_ok=True)
    db_path = out / "database.db"
    names = sorted(p.name for p in images.glob("*.jpg"))
    if len(names) < 3:
        raise SfmError(f"{images}: {len(names)} keyframes; structure from motion needs at least 3")

    # Each step's key holds only what changes its output, so a rerun with other mapping settings
    # keeps the SIFT and the matches (minutes), and other matching settings keep the SIFT.
    images_key = (read_marker(workspace, "keyframes") or {}).get("key", key)
    k_extract = extract_step_key(config, images_key)
    reused = []  # steps whose outputs came from an earlier run
    if is_done(workspace, "sfm_extract", k_extract) and db_path.exists():
        reused.append("sfm_extract")
    else:
        for stale in ("sfm_match", "sfm_map", "sfm_priors"):
            (workspace / f"{stale}.done.json").unlink(missing_ok=True)
        db_path.unlink(missing_ok=True)
        pycolmap.logging.minloglevel = 1  # warnings and errors only: keep job logs readable
        t0 = time.perf_counter()
        report(progress, 0.0, f"extracting SIFT from {len(names)} keyframes")
        reader = pycolmap.ImageReaderOptions(camera_model="PINHOLE",
                                             camera_params=",".join(f"{v:.6f}" for v in camera.params))
        if config.extractor in ("opencv", "colmap-pool"):
            features = extract_in_name_order(db_path, images, names, reader, config, progress, cancel)
        elif config.extractor == "colmap":
            from geoloc_studio.mapping.features import colmap_extraction_options

            extraction = colmap_extraction_options(1 if config.deterministic else config.num_threads,
                                                   config.max_num_features, config.sift_first_octave,
                                                   sift_detector(config))
            poll = _heartbeat(progress, 0.0, f"extracting SIFT from {len(names)} keyframes")
            _run_cancellable(pycolmap.extract_features, cancel, "feature extraction", poll, database_path=db_path,
                             image_path=images, image_names=names, camera_mode=pycolmap.CameraMode.SINGLE,
                             reader_options=reader, extraction_options=extraction, device=pycolmap.Device.cpu)
            features = None
        else:
            raise ValueError(f"SfmConfig.extractor: {config.extractor!r} is not 'colmap-pool', 'opencv' or 'colmap'")
        mark_done(workspace, "sfm_extract", k_extract, [],
                  {"images": len(names), "features": features, "elapsed_s": round(time.perf_counter() - t0, 3)})

    match_settings = ("matcher", "seed") + (("pair_window_m", "min_pair_neighbours", "match_ratio")
                                            if config.matcher == "travel" else ("overlap", "quadratic_overlap"))
    # v4: two threads of one COLMAP matcher had lost matches (match_travel_pairs), so older caches are matched again
    k_match = _step_key({f: getattr(config, f) for f in match_settings}
                        | {"one_thread": config.deterministic and config.matcher == "sequential"},
                        [k_extract, "match v4"])
    if is_done(workspace, "sfm_match", k_match):
        reused.append("sfm_match")
    else:
        (workspace / "sfm_map.done.json").unlink(missing_ok=True)
        t0 = time.perf_counter()
        _keep_matches_only_of(db_path, out / "matching.key", k_match)
        verification = pycolmap.TwoViewGeometryOptions()
        verification.ransac.random_seed = config.seed
        if config.matcher == "travel":
            chain = _keyframe_chainage(workspace, names)
            pairs = travel_pairs(chain, config.pair_window_m, config.min_pair_neighbours)
            info_m = match_travel_pairs(db_path, names, pairs, verification, config, progress, cancel)
        elif config.matcher == "sequential":
            matching = pycolmap.FeatureMatchingOptions(num_threads=1 if config.deterministic else config.num_threads,
                                                       use_gpu=False)
            pairing = pycolmap.SequentialPairingOptions(overlap=config.overlap,
                                                        quadratic_overlap=config.quadratic_overlap)
            # Pairs matched before an interruption are skipped by COLMAP: matching resumes.
            n_pairs = _sequential_pairs(len(names), config.overlap, config.quadratic_overlap)
            report(progress, 0.35, f"matching {n_pairs} sequential pairs")
            poll = _heartbeat(progress, 0.35, f"matching {n_pairs} sequential pairs")
            _run_cancellable(pycolmap.match_sequential, cancel, "feature matching", poll, database_path=db_path,
                             matching_options=matching, pairing_options=pairing, verification_options=verification,
                             device=pycolmap.Device.cpu)
            info_m = {"pairs": n_pairs}
        else:
            raise ValueError(f"SfmConfig.matcher: {config.matcher!r} is neither 'travel' nor 'sequential'")
        mark_done(workspace, "sfm_match", k_match, [], info_m | {"elapsed_s": round(time.perf_counter() - t0, 3)})

    k_map = map_step_key(config, k_match)
    model_dir = out / "model"
    if is_done(workspace, "sfm_map", k_map):
        reused.append("sfm_map")
    else:
        t0 = time.perf_counter()
        report(progress, 0.55, "incremental mapping")
        if on_mapping is not None:
            on_mapping()
        shutil.rmtree(out / "models", ignore_errors=True)
        (out / "models").mkdir()
        pycolmap.logging.minloglevel = 1  # warnings and errors only: keep job logs readable
        keypoints = median_keypoints(db_path)
        options = incremental_options(config, keypoints)

        def map_whole():
            return _run_cancellable(pycolmap.incremental_mapping, cancel, "incremental mapping",
                                    _heartbeat(progress, 0.55, f"incremental mapping of {len(names)} keyframes"),
                                    database_path=db_path, image_path=images, output_path=out / "models",
                                    options=options)

        clusters = None
        if config.map_split_max_keyframes and len(names) > config.map_split_max_keyframes + config.map_split_overlap:
            recs = map_in_clusters(db_path, images, out / "models", options, config, progress, cancel)
            merged = max(recs.values(), key=lambda r: r.num_reg_images()) if recs else None
            residual_m = merged_model_residual_m(merged, workspace, antenna_above_camera_m, config.prior_sigma_floor_m)
            kept = (residual_m is not None and residual_m <= config.map_split_check_m
                    and merged.num_reg_images() >= config.min_registered_share * len(names))
            clusters = {"rtk_similarity_residual_max_m": residual_m, "kept": kept}
            if not kept:  # a merge bent at the seam (seg-002: 9.9 m) or unchecked: map it in one piece
                report(progress, 0.55, "the merged clusters do not fit the RTK-grade fixes: mapping in one piece")
                shutil.rmtree(out / "models", ignore_errors=True)
                (out / "models").mkdir()
                recs = map_whole()
        else:
            recs = map_whole()
        if not recs:
            raise SfmError(f"{workspace}: incremental mapping found no initial pair among {len(names)} keyframes")
        rec = max(recs.values(), key=lambda r: r.num_reg_images())
        share = rec.num_reg_images() / len(names)
        if share < config.min_registered_share:
            raise SfmError(
                f"{workspace}: the largest SfM model registers only {rec.num_reg_images()} of {len(names)} keyframes "
                f"({share:.0%} < {config.min_registered_share:.0%}); the drive may be too fast, blurred or textureless")
        tmp = out / "model.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        rec.write_binary(str(tmp))
        replace_folder(tmp, model_dir)
        shutil.rmtree(out / "models", ignore_errors=True)
        mark_done(workspace, "sfm_map", k_map, sorted(model_dir.iterdir()),
                  {"registered": rec.num_reg_images(), "points": rec.num_points3D(), "models": len(recs),
                   "keypoints_median": keypoints, "ba_max_iterations": [options.ba_global_max_num_iterations,
                                                                       options.ba_local_max_num_iterations],
                   "clusters": clusters,
                   "elapsed_s": round(time.perf_counter() - t0, 3)})

    final_dir = model_dir
    if config.pose_priors:
        final_dir = out / "model_priors"
        k_priors = _step_key({f: getattr(config, f) for f in ("pose_priors", "prior_sigma_floor_m", "prior_robust_loss",
                                                           "prior_max_iterations", "seed")},
                             [k_map, repr(antenna_above_camera_m), "priors v1"])
        if is_done(workspace, "sfm_priors", k_priors):
            reused.append("sfm_priors")
        else:
            t0 = time.perf_counter()
            report(progress, 0.85, "bundle adjustment with the GNSS position priors")
            shutil.rmtree(final_dir, ignore_errors=True)
            info_p = adjust_with_gnss_priors(workspace, model_dir, final_dir, config, antenna_above_camera_m)
            info_p["elapsed_s"] = round(time.perf_counter() - t0, 3)
            mark_done(workspace, "sfm_priors", k_priors, sorted(final_dir.iterdir()) if info_p["applied"] else [], info_p)
        if not final_dir.is_dir():  # the priors were not applied: the model as mapped
            final_dir = model_dir

    report(progress, 0.9, "exporting the model")
    rec = pycolmap.Reconstruction(str(final_dir))
    info = export_model(rec, db_path, out / "export.npz")
    info["keyframes"] = len(names)
    info["reused_steps"] = reused
    if config.pose_priors:
        info["pose_priors"] = (read_marker(workspace, "sfm_priors") or {}).get("info", {})
    mark_done(workspace, STAGE, key, [out / "export.npz"], info)
    report(progress, 1.0, f"registered {info['registered']}/{len(names)} keyframes, {info['points']} points")
    return info


# what the mapping step's output depends on (its step key)
MAPPER_SETTINGS = ("init_min_tri_angle_deg", "init_max_forward_motion", "seed", "deterministic",
                   "min_registered_share", "ba_global_ratio", "ba_local_num_images",
                   "ba_global_ignore_redundant_points", "ba_global_max_iterations", "ba_local_max_iterations",
                   "ba_global_max_refinements", "ba_local_max_refinements", "ba_caps_min_keypoints",
                   "abs_pose_min_num_inliers", "map_split_max_keyframes", "map_split_overlap", "map_split_check_m")


def extract_step_key(config: SfmConfig, images_key: str) -> str:
    """The SIFT step's key: the settings that change its keypoints (features made under others
    are not reused) and the keyframes they come from."""
    return _step_key({f: getattr(config, f) for f in ("max_num_features", "extractor", "sift_first_octave", *SIFT_DETECTOR)}
                     | {"one_thread": config.deterministic and config.extractor == "colmap"},
                     [images_key, "extract v4"])


def map_step_key(config: SfmConfig, k_match: str) -> str:
    """The mapping step's key: every setting in MAPPER_SETTINGS (a model mapped under others is
    not reused) and the matches it stands on."""
    return _step_key({f: getattr(config, f) for f in MAPPER_SETTINGS}, [k_match, "map v3"])


def median_keypoints(db_path: Path) -> int:
    """The median number of keypoints per image in a COLMAP database."""
    import pycolmap

    db = pycolmap.Database.open(str(db_path))
    try:
        return int(np.median([db.num_keypoints_for_image(img.image_id) for img in db.read_all_images()]))
    finally:
        db.close()


def incremental_options(config: SfmConfig, keypoints_median: int):
    """COLMAP's incremental mapper as ``config`` says: seeded, intrinsics fixed (the camera_info's),
    its BA iteration caps only on keyframes with ``ba_caps_min_keypoints`` (``keypoints_median``)."""
    import pycolmap

    opts = pycolmap.IncrementalPipelineOptions()
    opts.num_threads = 1 if config.deterministic else config.num_threads
    opts.random_seed = config.seed
    opts.mapper.random_seed = config.seed
    opts.mapper.init_min_tri_angle = config.init_min_tri_angle_deg
    opts.mapper.init_max_forward_motion = config.init_max_forward_motion
    opts.mapper.abs_pose_min_num_inliers = config.abs_pose_min_num_inliers
    opts.ba_global_frames_ratio = opts.ba_global_points_ratio = config.ba_global_ratio
    opts.mapper.ba_local_num_images = config.ba_local_num_images
    opts.mapper.ba_global_ignore_redundant_points3D = config.ba_global_ignore_redundant_points
    capped = keypoints_median >= config.ba_caps_min_keypoints
    opts.ba_global_max_num_iterations = config.ba_global_max_iterations if capped else -1
    opts.ba_local_max_num_iterations = config.ba_local_max_iterations if capped else -1
    opts.ba_global_max_refinements = config.ba_global_max_refinements
    opts.ba_local_max_refinements = config.ba_local_max_refinements
    opts.ba_refine_focal_length = False
    opts.ba_refine_principal_point = False
    opts.ba_refine_extra_params = False
    opts.mapper.abs_pose_refine_focal_length = False
    opts.mapper.abs_pose_refine_extra_params = False
    return opts


def map_in_clusters(db_path: Path, images: Path, output: Path, incremental, config: SfmConfig,
                    progress: Progress | None = None, cancel: threading.Event | None = None) -> dict:
    """COLMAP's hierarchical pipeline: clusters of at most ``config.map_split_max_keyframes``
    keyframes (+ ``map_split_overlap`` shared with the neighbour), each mapped by the incremental
    mapper of ``incremental`` (one thread, seeded), ``config.num_threads`` clusters at a time,
    then merged. pycolmap gives it no cancellation token: a cancel lands when it returns."""
    import pycolmap

    check_cancel(cancel, "incremental mapping")
    report(progress, 0.55, f"incremental mapping in clusters of <= {config.map_split_max_keyframes} keyframes")
    recs = pycolmap.hierarchical_mapping(database_path=db_path, image_path=images, output_path=output,
                                         options=cluster_options(config, incremental))
    check_cancel(cancel, "incremental mapping")
    return recs


def cluster_options(config: SfmConfig, incremental):
    """COLMAP's hierarchical pipeline as ``config`` says, each cluster mapped by ``incremental``."""
    import pycolmap

    opts = pycolmap.HierarchicalPipelineOptions()
    opts.incremental_options = incremental
    # COLMAP splits num_threads among the workers: one each, so every cluster maps as the one mapper does
    opts.num_workers = opts.num_threads = max(config.num_threads, 1)
    opts.clustering_options.leaf_max_num_images = config.map_split_max_keyframes
    opts.clustering_options.image_overlap = config.map_split_overlap
    return opts


def merged_model_residual_m(rec, workspace: Path, antenna_above_camera_m: float, sigma_floor_m: float) -> float | None:
    """The largest distance (m) between a keyframe with an RTK-grade fix (sigma_h <= 0.1 m) and that
    fix, after the similarity that best maps the model's keyframe centres onto them (Umeyama);
    None with fewer than 3 such keyframes. A model mapped in one piece drifts a few decimetres
    over a segment; clusters merged at the wrong angle miss by metres."""
    if rec is None:
        return None
    priors, _origin = keyframe_priors(workspace, antenna_above_camera_m, sigma_floor_m)
    pairs = [(priors[rec.image(i).name][0], rec.image(i).projection_center()) for i in sorted(rec.reg_image_ids())
             if rec.image(i).name in priors and np.sqrt(priors[rec.image(i).name][1][0, 0]) <= 0.1]
    if len(pairs) < 3:
        return None
    from geoloc_studio.mapping.georef import umeyama

    fix = np.array([p for p, _ in pairs])
    cam = np.array([c for _, c in pairs])
    return float(np.linalg.norm(umeyama(cam, fix).apply(cam) - fix, axis=1).max())


def _worker_failed(subject, what: str, k: int, exit_code: int, log: Path) -> SfmError:
    """The error of worker process ``k`` that failed at ``what``: COLMAP's own last log line and
    where the whole log is kept (not its traceback)."""
    last = (log.read_text(errors="replace").strip().splitlines() or ["no message"])[-1]
    return SfmError(f"{subject}: {what} failed in worker {k} (exit {exit_code}): {last} (its log: {log})")


class _SiftShards:
    """COLMAP's SIFT of ``names`` in ``config.num_threads`` processes of ``sift_shard`` (the k-th
    takes every n-th name, so the name-order writer finds them ready in turn); their files and
    logs in ``work``."""

    def __init__(self, images: Path, names: list[str], work: Path, config: SfmConfig):
        import json
        import subprocess
        import sys

        shutil.rmtree(work, ignore_errors=True)
        work.mkdir()
        self.work, self.stop = work, work / "stop"
        n = min(config.num_threads, len(names))
        self.owner = {name: k % n for k, name in enumerate(names)}
        self.names = names
        self.procs = []
        for k in range(n):
            job = {"images": str(images), "names": names[k::n], "out": str(work), "stop": str(self.stop),
                   "max_num_features": config.max_num_features, "first_octave": config.sift_first_octave,
                   "detector": sift_detector(config)}
            (work / f"job{k}.json").write_text(json.dumps(job))
            with (work / f"shard{k}.log").open("w") as log:
                self.procs.append(subprocess.Popen(
                    [sys.executable, "-m", "geoloc_studio.mapping.sift_shard", str(work / f"job{k}.json")],
                    stdin=subprocess.DEVNULL, stdout=log, stderr=log))

    def results(self, cancel: threading.Event | None):
        """(keypoints, descriptors) of each name in name order, as the shards write them."""
        for name in self.names:
            path = self.work / f"{name}.npz"
            while not path.exists():
                check_cancel(cancel, "feature extraction")
                proc = self.procs[self.owner[name]]
                if proc.poll() is not None and not path.exists():
                    raise _worker_failed(name, "feature extraction", self.owner[name], proc.returncode,
                                         self.work / f"shard{self.owner[name]}.log")
                time.sleep(0.02)
            with np.load(path) as z:
                xy, desc = z["xy"], z["desc"]
            path.unlink()
            yield xy, desc

    def close(self) -> None:
        """Stop the shards (a cancel or an error: between images), wait for them, and clear up
        unless one failed (its log is kept)."""
        self.stop.touch()
        for proc in self.procs:
            proc.wait()
        if all(p.returncode == 0 for p in self.procs):
            shutil.rmtree(self.work, ignore_errors=True)


def extract_in_name_order(db_path: Path, images: Path, names: list[str], reader, config: SfmConfig,
                   progress: Progress | None = None, cancel: threading.Event | None = None) -> dict:
    """SIFT of every keyframe (COLMAP's, or OpenCV's by
    :func:`~geoloc_studio.mapping.features.opencv_sift`, as ``config.extractor`` says; at most
    ``max_num_features``), images in ``num_threads`` processes (COLMAP's) or threads (OpenCV's),
    written to a new COLMAP database in name order: the image ids, keypoints and descriptors do
    not depend on which worker finished first."""
    import cv2
    import pycolmap

    from geoloc_studio.mapping.features import colmap_sift_file, opencv_sift

    pycolmap.Database.open(str(db_path)).close()  # import_images wants the database to exist
    pycolmap.import_images(db_path, images, pycolmap.CameraMode.SINGLE, names, reader)

    counts = []
    # COLMAP's SIFT in processes (pycolmap holds the GIL while it extracts: two threads took as
    # long as one), OpenCV's on threads (it releases the GIL); either way written in name order
    shards = None
    if config.extractor == "colmap-pool" and config.num_threads > 1:
        shards = _SiftShards(images, names, db_path.parent / "sift", config)
        results = shards.results(cancel)
    else:
        local = threading.local()  # one OpenCV SIFT per thread

        def one(name: str) -> tuple[np.ndarray, np.ndarray]:
            if config.extractor == "colmap-pool":
                return colmap_sift_file(str(images / name), config.max_num_features, config.sift_first_octave,
                                        sift_detector(config))
            if not hasattr(local, "sift"):
                # OpenCV divides its contrast threshold by the scales per octave, COLMAP does not
                local.sift = cv2.SIFT_create(nfeatures=config.max_num_features,
                                             nOctaveLayers=config.sift_octave_resolution,
                                             contrastThreshold=config.sift_peak_threshold * config.sift_octave_resolution,
                                             edgeThreshold=config.sift_edge_threshold)
            grey = cv2.imread(str(images / name), cv2.IMREAD_GRAYSCALE)
            return opencv_sift(local.sift, grey, scale=2.0 ** -(config.sift_first_octave + 1))

        pool = ThreadPoolExecutor(max(config.num_threads, 1))
        results = pool.map(one, names)
    db = pycolmap.Database.open(str(db_path))
    try:
        ids = {img.name: img.image_id for img in db.read_all_images()}
        for k, (name, (xy, desc)) in enumerate(zip(names, results, strict=True)):
            check_cancel(cancel, "feature extraction")
            db.write_keypoints(ids[name], xy.astype(np.float32))
            db.write_descriptors(ids[name], pycolmap.FeatureDescriptors(pycolmap.FeatureExtractorType.SIFT, desc))
            counts.append(len(xy))
            if k % 20 == 0:
                report(progress, 0.35 * k / len(names), f"extracting SIFT: keyframe {k}/{len(names)}")
    finally:
        if shards is not None:
            shards.close()
        else:
            pool.shutdown(wait=True, cancel_futures=True)  # a cancel lands without extracting the rest
        db.close()
    return {"median": int(np.median(counts)), "min": int(np.min(counts))}


def _keep_matches_only_of(db_path: Path, key_file: Path, key: str) -> None:
    """Pairs already in the database are skipped by both matchers (an interrupted run resumes),
    so matches written under other settings are cleared first."""
    import pycolmap

    if key_file.is_file() and key_file.read_text() == key:
        return
    db = pycolmap.Database.open(str(db_path))
    try:
        db.clear_matches()
        db.clear_two_view_geometries()
    finally:
        db.close()
    atomic_write_text(key_file, key)


def _keyframe_chainage(workspace: Path, names: list[str]) -> np.ndarray:
    from geoloc_studio.mapping.keyframes import load_keyframes

    by_name = {k["name"]: k["chainage_m"] for k in load_keyframes(workspace)["keyframes"]}
    return np.array([by_name[n] for n in names], float)


def travel_pairs(chainage_m: np.ndarray, window_m: float, min_neighbours: int) -> list[tuple[int, int]]:
    """Index pairs (i < j) of keyframes whose chainage lies within ``window_m`` of each other,
    and every keyframe with its next ``min_neighbours`` (a chainage that stalls or jumps, e.g.
    where image motion stood in for GNSS, still gets its neighbours)."""
    c = np.asarray(chainage_m, float)
    pairs = []
    for i in range(len(c)):
        for j in range(i + 1, len(c)):
            if j - i > min_neighbours and not abs(c[j] - c[i]) <= window_m:
                if j - i > 4 * min_neighbours:  # keyframes are in time order: a stall ends within a few
                    break
                continue
            pairs.append((i, j))
    return pairs


def match_travel_pairs(db_path: Path, names: list[str], pairs: list[tuple[int, int]], verification,
                       config: SfmConfig, progress: Progress | None = None, cancel: threading.Event | None = None,
                       chunk: int = 64) -> dict:
    """Match and verify ``pairs`` (indices into ``names``) with COLMAP: ``num_threads`` processes
    of one COLMAP thread each (``match_shard``), each on its share of the pairs in its own copy
    of the database, ``chunk`` pairs per call; their rows are then copied into ``db_path``.

    Not one COLMAP matcher on two threads: that lost matches under load. A 160 m canyon built
    twice from byte-identical SIFT got 0 against 208 raw matches for one pair and 74 against 162
    for the next (the same image first in both; the build under the higher load lost them), and
    the test scene's same-inputs test failed that way about once in six CI runs. Each pair's
    matches and geometry depend on that pair alone (each image's faiss index is built alone, the
    RANSAC is reseeded per pair), so any number of processes writes the same rows. A cancel lands
    between chunks; the pairs finished by then are kept, and COLMAP skips them when matching
    resumes."""
    import pickle
    import queue
    import sqlite3
    import subprocess
    import sys
    from contextlib import ExitStack, closing

    import pycolmap

    from geoloc_studio.mapping.match_shard import ShardJob

    matching = pycolmap.FeatureMatchingOptions(num_threads=1, use_gpu=False)
    matching.sift.max_ratio = config.match_ratio
    what = f"matching {len(pairs)} pairs within {config.pair_window_m:g} m of travel"
    n = max(1, min(config.num_threads, -(-len(pairs) // chunk)))
    shards = [pairs[k * len(pairs) // n:(k + 1) * len(pairs) // n] for k in range(n)]
    work = db_path.parent / "matching"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    stop = work / "stop"
    done: queue.Queue[int] = queue.Queue()
    procs, readers = [], []
    report(progress, 0.35, f"{what}: 0/{len(pairs)}")
    with ExitStack() as logs:
        try:
            for k, shard in enumerate(shards):
                shutil.copyfile(db_path, work / f"shard{k}.db")
                job = ShardJob(str(work / f"shard{k}.db"), str(work / f"pairs{k}.txt"),
                               [(names[i], names[j]) for i, j in shard], matching, verification, chunk, str(stop))
                (work / f"job{k}.pickle").write_bytes(pickle.dumps(job))
                log = logs.enter_context((work / f"shard{k}.log").open("w"))
                proc = subprocess.Popen(
                    [sys.executable, "-m", "geoloc_studio.mapping.match_shard", str(work / f"job{k}.pickle")],
                    stdout=subprocess.PIPE, stderr=log, text=True)
                procs.append(proc)
                readers.append(threading.Thread(target=lambda out=proc.stdout: [done.put(int(line)) for line in out],
                                                daemon=True))
                readers[-1].start()
            matched = 0
            while any(p.poll() is None for p in procs) or not done.empty():
                try:
                    matched += done.get(timeout=0.2)
                    report(progress, 0.35 + 0.2 * matched / max(len(pairs), 1), f"{what}: {matched}/{len(pairs)}")
                except queue.Empty:
                    pass
                if cancel is not None and cancel.is_set() and not stop.exists():
                    stop.touch()
        finally:
            stop.touch()
            for proc in procs:
                proc.wait()
            for t in readers:
                t.join()
    failed = {k: p.returncode for k, p in enumerate(procs) if p.returncode != 0}
    with closing(sqlite3.connect(db_path)) as db:
        for k in range(len(procs)):
            if k in failed:
                continue
            db.execute("ATTACH DATABASE ? AS shard", (str(work / f"shard{k}.db"),))
            db.execute("INSERT OR IGNORE INTO matches SELECT * FROM shard.matches")
            db.execute("INSERT OR IGNORE INTO two_view_geometries SELECT * FROM shard.two_view_geometries")
            db.commit()
            db.execute("DETACH DATABASE shard")
    if failed:
        k, code = min(failed.items())
        raise _worker_failed(db_path, "feature matching", k, code, work / f"shard{k}.log")
    shutil.rmtree(work, ignore_errors=True)
    check_cancel(cancel, "feature matching")
    db = pycolmap.Database.open(str(db_path))
    try:
        verified = int(db.num_verified_image_pairs())
    finally:
        db.close()
    return {"pairs": len(pairs), "verified_pairs": verified}


def keyframe_priors(workspace: Path, antenna_above_camera_m: float, sigma_floor_m: float
                    ) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """Per keyframe name with a GNSS position: (camera centre prior in a local metric frame,
    its 3x3 covariance from the fix's reported sigmas), and that frame's origin in the project CRS.

    The origin (the mean fix, whole metres) keeps the coordinates small for the solver; the
    prior is the fix read at the keyframe's stamp, lowered by the antenna's lever arm."""
    from geoloc_studio.mapping.keyframes import load_keyframes

    records = [k for k in load_keyframes(workspace)["keyframes"] if k.get("fix")]
    if not records:
        return {}, np.zeros(3)
    xyz = np.array([[k["fix"]["x_m"], k["fix"]["y_m"], k["fix"]["z_m"] - antenna_above_camera_m] for k in records])
    origin = np.round(xyz.mean(axis=0))
    out = {}
    for k, p in zip(records, xyz, strict=True):
        sh, sv = k["fix"].get("sigma_h_m"), k["fix"].get("sigma_v_m")
        if sh is None or not np.isfinite(sh):
            continue  # a position without a reported sigma has no honest weight
        sv = sv if sv is not None and np.isfinite(sv) else 2.0 * sh
        sig = np.maximum([sh, sh, sv], sigma_floor_m)
        out[k["name"]] = (p - origin, np.diag(sig ** 2))
    return out, origin


def adjust_with_gnss_priors(workspace: Path, model_dir: Path, dest: Path, config: SfmConfig,
                            antenna_above_camera_m: float = 0.0) -> dict:
    """Bundle-adjust the model in ``model_dir`` with the keyframes' GNSS positions as pose priors
    (COLMAP's PosePriorBundleAdjuster: it first aligns the model to the priors by a seeded RANSAC,
    then adds each prior as a Mahalanobis residual on the camera centre); write it to ``dest``
    in the local metric frame of :func:`keyframe_priors`. With fewer than 3 priors (fixes
    without a reported sigma get none) nothing is written and the info says so."""
    import pycolmap

    priors_by_name, origin = keyframe_priors(workspace, antenna_above_camera_m, config.prior_sigma_floor_m)
    rec = pycolmap.Reconstruction(str(model_dir))
    image_ids = sorted(rec.reg_image_ids())
    n_priors = sum(rec.image(i).name in priors_by_name for i in image_ids)
    if n_priors < 3:  # nothing to weigh honestly (e.g. a receiver that reports no covariance)
        return {"priors": n_priors, "applied": False,
                "why": "fewer than 3 keyframes have a GNSS position with a reported sigma"}
    sigmas = np.sqrt(np.array([np.diag(priors_by_name[rec.image(i).name][1]) for i in image_ids
                               if rec.image(i).name in priors_by_name]))
    solve_with_position_priors(rec, priors_by_name, config.prior_max_iterations, config.seed,
                               1 if config.deterministic else config.num_threads, config.prior_robust_loss,
                               str(workspace))
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    rec.write_binary(str(tmp))
    replace_folder(tmp, dest)
    resid = np.array([np.linalg.norm(rec.image(i).projection_center() - priors_by_name[rec.image(i).name][0])
                      for i in image_ids if rec.image(i).name in priors_by_name])
    return {"priors": n_priors, "applied": True, "priors_sigma_h_le_0.1m": int((sigmas[:, 0] <= 0.1).sum()),
            "origin_m": origin.tolist(), "prior_residual_median_m": float(np.median(resid)),
            "robust_loss": config.prior_robust_loss}


def solve_with_position_priors(rec, priors_by_name: dict[str, tuple[np.ndarray, np.ndarray]], max_iterations: int,
                               seed: int, num_threads: int, robust_loss: bool, what: str,
                               robust_reprojection: bool = False) -> None:
    """Bundle-adjust ``rec`` in place with a camera-centre prior (position, 3x3 covariance) for every
    registered image named in ``priors_by_name``: COLMAP's PosePriorBundleAdjuster, intrinsics fixed,
    points free. It first aligns the model to the priors by RANSAC (seeded here; COLMAP's default is
    not), a near-identity for a model that is already in the priors' frame. ``robust_loss``: a Cauchy
    loss on the prior residuals; ``robust_reprojection``: one (scale 1 px) on the reprojection errors."""
    import pycolmap

    image_ids = sorted(rec.reg_image_ids())
    priors = []
    for iid in image_ids:
        img = rec.image(iid)
        if img.name in priors_by_name:
            pos, cov = priors_by_name[img.name]
            pp = pycolmap.PosePrior()
            pp.position, pp.position_covariance = pos, cov
            pp.coordinate_system = pycolmap.PosePriorCoordinateSystem.CARTESIAN
            pp.corr_data_id = img.data_id
            priors.append(pp)
    ba = pycolmap.BundleAdjustmentOptions()
    ba.refine_focal_length = ba.refine_principal_point = ba.refine_extra_params = False
    ba.print_summary = False
    ba.ceres.solver_options.max_num_iterations = max_iterations
    ba.ceres.solver_options.num_threads = num_threads
    if robust_reprojection:
        ba.ceres.loss_function_type = pycolmap.LossFunctionType.CAUCHY
    bac = pycolmap.BundleAdjustmentConfig()
    for iid in image_ids:
        bac.add_image(iid)
    for cid in rec.cameras:
        bac.set_constant_cam_intrinsics(cid)
    popts = pycolmap.PosePriorBundleAdjustmentOptions()
    popts.alignment_ransac.random_seed = seed
    popts.alignment_ransac.num_threads = 1
    if robust_loss:
        popts.ceres.prior_position_loss_function_type = pycolmap.LossFunctionType.CAUCHY
    summary = pycolmap.create_pose_prior_bundle_adjuster(ba, popts, bac, priors, rec).solve()
    if not summary.is_solution_usable():
        raise SfmError(f"{what}: the bundle adjustment with position priors found no usable solution "
                       f"({summary.termination_type})")


def _step_key(settings: dict, upstream: list[str]) -> str:
    import hashlib
    import json

    return hashlib.sha256(json.dumps({"settings": settings, "upstream": upstream}, sort_keys=True).encode()).hexdigest()


def _sequential_pairs(n: int, overlap: int, quadratic: bool) -> int:
    """How many image pairs COLMAP's sequential matching forms among ``n`` images (each image
    with its next ``overlap``, and with quadratic overlap also those 2^k further)."""
    pairs = set()
    for i in range(n):
        for j in range(i + 1, min(i + 1 + overlap, n)):
            pairs.add((i, j))
        if quadratic:
            for k in range(overlap):
                j = i + 2 ** k
                if j < n:
                    pairs.add((i, j))
    return max(len(pairs), 1)


def export_model(rec, db_path: Path, dest: Path) -> dict:
    """Write the arrays of a reconstruction (with mean descriptors from the database) to ``dest``."""
    import pycolmap

    db = pycolmap.Database.open(str(db_path))
    try:
        image_ids = sorted(rec.reg_image_ids(), key=lambda i: rec.image(i).name)
        pids = np.array(sorted(rec.point3D_ids()), np.int64)
        row = {int(p): i for i, p in enumerate(pids)}
        desc_sum = np.zeros((len(pids), 128), np.float64)
        desc_n = np.zeros(len(pids), np.int64)
        poses = []
        for iid in image_ids:
            img = rec.image(iid)
            poses.append(img.cam_from_world().matrix())
            d = np.asarray(db.read_descriptors(iid).data, np.float64)
            for idx, p2 in enumerate(img.points2D):
                if p2.has_point3D():
                    r = row[int(p2.point3D_id)]
                    desc_sum[r] += d[idx]
                    desc_n[r] += 1
    finally:
        db.close()
    pts = [rec.point3D(int(p)) for p in pids]
    buf = io.BytesIO()
    np.savez(
        buf,
        image_names=np.array([rec.image(i).name for i in image_ids]),
        cam_from_world=np.array(poses),
        points=np.array([p.xyz for p in pts]).reshape(-1, 3),
        colors=np.array([p.color for p in pts], np.uint8).reshape(-1, 3),
        track_len=np.array([p.track.length() for p in pts], np.int64),
        reproj_err_px=np.array([p.error for p in pts], np.float64),
        descriptors=(desc_sum / np.maximum(desc_n, 1)[:, None]).astype(np.float32),
    )
    atomic_write_bytes(dest, buf.getvalue())
    return {"registered": len(image_ids), "points": int(len(pids)),
            "mean_track_length": float(rec.compute_mean_track_length()),
            "mean_reprojection_error_px": float(rec.compute_mean_reprojection_error())}


def load_export(workspace: Path) -> dict:
    path = Path(workspace) / "sfm" / "export.npz"
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
