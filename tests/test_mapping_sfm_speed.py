"""SfM's faster steps stay deterministic: SIFT (COLMAP's or OpenCV's) on several threads written in name order,
pairs chosen by the distance driven, matching in chunks that cancel and resume to what a fresh
run writes (real pycolmap and OpenCV on a few rendered street frames)."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from geoloc_studio.errors import CancelledError
from geoloc_studio.mapping.sfm import SfmConfig, SfmError, extract_in_name_order, match_travel_pairs, travel_pairs
from mapping_fixtures import CAMERA, Street, make_drive


def test_pairs_follow_the_distance_driven_not_the_keyframe_count():
    # 0.75 m apart, then a stretch at 2 m (a faster drive): the window is metres, not keyframes
    chain = np.concatenate([np.arange(0, 6, 0.75), 6 + np.arange(1, 9) * 2.0])
    pairs = travel_pairs(chain, window_m=4.0, min_neighbours=1)
    assert all(abs(chain[j] - chain[i]) <= 4.0 or j == i + 1 for i, j in pairs)
    assert (0, 5) in pairs and (0, 6) not in pairs  # 3.75 m in, 4.5 m out
    assert (10, 12) in pairs and (10, 13) not in pairs  # 4 m in, 6 m out
    # every keyframe has its next one, even across a jump the chainage makes
    jump = np.array([0.0, 0.7, 1.4, 30.0, 30.7])
    assert {(0, 1), (1, 2), (2, 3), (3, 4)} <= set(travel_pairs(jump, 5.0, 1))
    assert (2, 3) not in travel_pairs(jump, 5.0, 0)


@pytest.fixture(scope="module")
def keyframes(tmp_path_factory):
    import cv2

    root = tmp_path_factory.mktemp("kf")
    street = Street(length_m=20)
    frames, _fixes, _truth, _, _ = make_drive(street, 2, 9, 0.7)
    images = root / "keyframes"
    images.mkdir()
    names = []
    for k, f in enumerate(frames):
        names.append(f"{k:05d}.jpg")
        cv2.imwrite(str(images / names[-1]), f.rgb()[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])
    return images, names


def _reader():
    import pycolmap

    return pycolmap.ImageReaderOptions(camera_model="PINHOLE", camera_params=",".join(f"{v:.6f}" for v in CAMERA.params))


def _features(db_path):
    import pycolmap

    db = pycolmap.Database.open(str(db_path))
    try:
        return {img.name: (img.image_id, np.asarray(db.read_keypoints(img.image_id)).tobytes(),
                           np.asarray(db.read_descriptors(img.image_id).data).tobytes())
                for img in db.read_all_images()}
    finally:
        db.close()


@pytest.mark.parametrize("extractor", ["colmap-pool", "opencv"])
def test_features_are_the_same_on_one_or_two_threads(keyframes, tmp_path, extractor):
    images, names = keyframes
    got = {}
    for threads in (1, 2):
        db_path = tmp_path / f"t{threads}.db"
        config = SfmConfig(num_threads=threads, max_num_features=800, extractor=extractor)
        info = extract_in_name_order(db_path, images, names, _reader(), config)
        got[threads] = _features(db_path)
        # COLMAP caps the keypoints; each may give two descriptors (max_num_orientations 2)
        assert 100 < info["min"] <= info["median"] <= 2 * 800
    assert got[1] == got[2]
    # image ids follow the names (COLMAP's own extraction numbers them as threads finish)
    assert [got[2][n][0] for n in names] == list(range(1, len(names) + 1))


def test_colmap_sift_on_two_workers_runs_outside_the_callers_process(keyframes, tmp_path):
    # pycolmap holds the GIL while it extracts: two threads of it took as long as one
    # (docs/mapping.md, session 7), so with num_threads > 1 no extractor is made in this process
    from geoloc_studio.mapping import features

    images, names = keyframes
    features._COLMAP_EXTRACTORS.clear()
    extract_in_name_order(tmp_path / "p.db", images, names, _reader(), SfmConfig(num_threads=2, max_num_features=800))
    assert features._COLMAP_EXTRACTORS == {}
    extract_in_name_order(tmp_path / "t.db", images, names, _reader(), SfmConfig(num_threads=1, max_num_features=800))
    assert [key[:2] for key in features._COLMAP_EXTRACTORS] == [(800, -1)]  # (cap, octave, detector)
    assert _features(tmp_path / "p.db") == _features(tmp_path / "t.db")


def test_sift_workers_start_under_a_textual_stderr_and_keep_the_terminal_clean(keyframes, tmp_path):
    """Inside the Textual app sys.stderr's fileno is -1 (a multiprocessing pool then fails to
    start: "bad value(s) in fds_to_keep"), and the workers' COLMAP log must not reach the
    terminal the app draws on. A fresh interpreter with such a stderr."""
    import subprocess
    import sys
    import textwrap

    images, names = keyframes
    script = textwrap.dedent(f"""
        import io, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        class Capture(io.StringIO):  # what Textual puts in sys.stderr
            def fileno(self):
                return -1
        sys.stderr = Capture()
        sys.excepthook = lambda *exc: __import__("traceback").print_exception(*exc, file=sys.__stderr__)
        from pathlib import Path
        from geoloc_studio.mapping.sfm import SfmConfig, extract_in_name_order
        from test_mapping_sfm_speed import _reader
        info = extract_in_name_order(Path({str(tmp_path / "f.db")!r}), Path({str(images)!r}),
                                     {names!r}, _reader(), SfmConfig(num_threads=2, max_num_features=800))
        print(info["median"])
        """)
    done = subprocess.run([sys.executable, "-c", script], check=False, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert int(done.stdout.split()[-1]) > 100
    assert "sift.cc" not in done.stderr  # COLMAP's INFO lines would be "... sift.cc:764] Creating SIFT ..."
    assert not (tmp_path / "sift").exists()  # the shards' files and logs cleared up


def test_a_failed_sift_worker_says_why_and_keeps_its_log(keyframes, tmp_path):
    import shutil

    images, names = keyframes
    broken = tmp_path / "keyframes"
    shutil.copytree(images, broken)
    (broken / names[3]).write_bytes(b"not a jpeg")
    with pytest.raises(SfmError, match=rf"{names[3]}: feature extraction failed in worker 1 \(exit 1\): .*its log: "):
        extract_in_name_order(tmp_path / "f.db", broken, names, _reader(), SfmConfig(num_threads=2, max_num_features=800))
    assert (tmp_path / "sift" / "shard1.log").is_file()


@pytest.mark.parametrize("extractor", ["colmap-pool", "opencv"])
def test_first_octave_zero_skips_the_doubled_image(keyframes, tmp_path, extractor):
    # -1 doubles the image before SIFT (the finest keypoints, ~4x the pixels); 0 starts at the
    # image as it is: the finest scale's keypoints are gone, the coarser ones remain
    images, names = keyframes
    got = {}
    for octave in (-1, 0):
        config = SfmConfig(max_num_features=8000, extractor=extractor, sift_first_octave=octave, num_threads=2)
        got[octave] = extract_in_name_order(tmp_path / f"o{octave}.db", images, names, _reader(), config)
    assert got[0]["min"] > 100 and got[0]["median"] < 0.7 * got[-1]["median"]


@pytest.mark.parametrize("extractor", ["colmap-pool", "opencv"])
def test_the_sift_detector_settings_reach_the_extractor_and_key_the_extraction(keyframes, tmp_path, extractor):
    # more scales per octave and lower peak and edge thresholds find more keypoints at octave 0
    # (a canyon's keyframes: 594 -> 1018; docs/mapping.md, session 8), on either extractor
    import dataclasses

    from geoloc_studio.mapping.sfm import SIFT_DETECTOR, extract_step_key

    images, names = keyframes
    plain = SfmConfig(max_num_features=8000, extractor=extractor, sift_first_octave=0, num_threads=2)
    dense = dataclasses.replace(plain, sift_octave_resolution=6, sift_peak_threshold=0.001, sift_edge_threshold=20.0)
    got = {c.sift_octave_resolution: extract_in_name_order(tmp_path / f"r{c.sift_octave_resolution}.db", images,
                                                           names, _reader(), c) for c in (plain, dense)}
    assert got[6]["median"] > 1.2 * got[3]["median"]
    base = extract_step_key(plain, "keyframes")
    for name in SIFT_DETECTOR:  # features made under other detector settings are never reused
        assert extract_step_key(dataclasses.replace(plain, **{name: getattr(dense, name)}), "keyframes") != base, name


def _pairs_written(db_path, names, pairs):
    import pycolmap

    db = pycolmap.Database.open(str(db_path))
    try:
        ids = {img.name: img.image_id for img in db.read_all_images()}
        out = {}
        for i, j in pairs:
            a, b = ids[names[i]], ids[names[j]]
            if db.exists_two_view_geometry(a, b):
                g = db.read_two_view_geometry(a, b)
                out[(i, j)] = (np.asarray(db.read_matches(a, b)).tobytes(), int(g.config),
                               np.asarray(g.inlier_matches).tobytes())
        return out
    finally:
        db.close()


def test_cancelled_matching_resumes_to_what_a_fresh_run_writes(keyframes, tmp_path):
    import shutil

    import pycolmap

    images, names = keyframes
    config = SfmConfig(num_threads=2, max_num_features=800)
    base = tmp_path / "features.db"
    extract_in_name_order(base, images, names, _reader(), config)
    pairs = travel_pairs(np.arange(len(names)) * 0.7, 3.0, 1)
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = config.seed

    fresh = tmp_path / "fresh.db"
    shutil.copy(base, fresh)
    info = match_travel_pairs(fresh, names, pairs, verification, config, chunk=4)
    assert info["pairs"] == len(pairs) and info["verified_pairs"] >= len(pairs) - 2
    want = _pairs_written(fresh, names, pairs)
    assert len(want) == len(pairs)
    assert not (tmp_path / "matching").exists()  # the worker processes' databases are gone

    # One worker process writes what two do: each pair's rows depend on that pair alone.
    one = tmp_path / "one" / "one.db"
    one.parent.mkdir()
    shutil.copy(base, one)
    match_travel_pairs(one, names, pairs, verification, SfmConfig(num_threads=1, max_num_features=800), chunk=4)
    assert _pairs_written(one, names, pairs) == want

    resumed = tmp_path / "resumed" / "resumed.db"
    resumed.parent.mkdir()
    shutil.copy(base, resumed)
    cancel = threading.Event()

    def progress(_frac, msg):
        if not msg.endswith(f": 0/{len(pairs)}"):  # a first chunk is done
            cancel.set()

    with pytest.raises(CancelledError):
        match_travel_pairs(resumed, names, pairs, verification, config, progress, cancel, chunk=4)
    # Whole chunks, each worker's current one at most after the cancel, every pair as a fresh run wrote it
    part = _pairs_written(resumed, names, pairs)
    assert 4 <= len(part) <= len(pairs) - 4 and all(want[k] == v for k, v in part.items()), (len(part), len(pairs))
    match_travel_pairs(resumed, names, pairs, verification, config, chunk=4)
    assert _pairs_written(resumed, names, pairs) == want


def test_a_damaged_database_fails_matching_naming_it_and_colmaps_reason(tmp_path):
    import pycolmap

    db = tmp_path / "database.db"
    db.write_bytes(b"not a database\n" * 100)
    with pytest.raises(SfmError) as err:
        match_travel_pairs(db, ["a.jpg", "b.jpg"], [(0, 1)], pycolmap.TwoViewGeometryOptions(), SfmConfig())
    text = str(err.value)
    assert text.startswith(f"{db}: feature matching failed in worker 0 (exit 1): RuntimeError: ")
    assert "Traceback" not in text and text.endswith(f"(its log: {tmp_path / 'matching' / 'shard0.log'})")


def test_the_mapper_settings_reach_colmap_and_key_the_mapping_step():
    """The mapper's bundle-adjustment settings go to COLMAP as set, and each one keys the mapping
    step: a model mapped under other settings is never reused. The default is COLMAP's own mapper
    (docs/mapping.md, session 8: session 5's faster one bent the narrow canyon under seeds 1 and 2)."""
    import dataclasses

    import pycolmap

    from geoloc_studio.mapping.sfm import MAPPER_SETTINGS, incremental_options, map_step_key

    cfg = SfmConfig()
    opts = incremental_options(cfg, keypoints_median=1600)
    colmap = pycolmap.IncrementalPipelineOptions()
    assert opts.mapper.ba_global_ignore_redundant_points3D is colmap.mapper.ba_global_ignore_redundant_points3D is False
    assert opts.ba_global_frames_ratio == opts.ba_global_points_ratio == colmap.ba_global_frames_ratio == 1.1
    assert (opts.ba_global_max_num_iterations, opts.ba_global_max_refinements) == (-1, 5)
    assert (opts.ba_local_max_num_iterations, opts.ba_local_max_refinements, opts.mapper.ba_local_num_images) == (-1, 2, 6)
    assert opts.num_threads == 1 and opts.random_seed == opts.mapper.random_seed == 0  # deterministic
    # keyframes 1.5 m apart register at 20 PnP inliers (COLMAP's 30 broke the narrow canyon's model; session 9)
    assert opts.mapper.abs_pose_min_num_inliers == 20 < colmap.mapper.abs_pose_min_num_inliers
    # caps set: keyframes with few keypoints (first octave 0: ~560 on the 160 m canyon) are still
    # mapped with COLMAP's own iteration limits: capped, that model bent (docs/mapping.md, session 7)
    capped = dataclasses.replace(cfg, ba_global_max_iterations=20, ba_local_max_iterations=10, ba_global_max_refinements=1)
    many = incremental_options(capped, keypoints_median=1600)
    assert (many.ba_global_max_num_iterations, many.ba_local_max_num_iterations) == (20, 10)
    few = incremental_options(capped, keypoints_median=cfg.ba_caps_min_keypoints - 1)
    assert (few.ba_global_max_num_iterations, few.ba_local_max_num_iterations) == (-1, -1)
    assert (few.ba_global_max_refinements, few.ba_local_max_refinements) == (1, 2)
    base = map_step_key(cfg, "matches")
    for name in MAPPER_SETTINGS:
        value = getattr(cfg, name)
        other = (not value) if isinstance(value, bool) else value + 1
        assert map_step_key(dataclasses.replace(cfg, **{name: other}), "matches") != base, name
    assert map_step_key(cfg, "other matches") != base


def test_the_mapping_in_clusters_maps_each_on_one_thread_with_the_mappers_settings():
    """Clusters of at most map_split_max_keyframes (+ the overlap), num_threads of them at a time,
    each on one thread (COLMAP divides num_threads among its workers) with the one mapper's settings
    and seed: the same inputs give the same pack (docs/mapping.md, session 10)."""
    import dataclasses

    from geoloc_studio.mapping.sfm import cluster_options, incremental_options

    cfg = dataclasses.replace(SfmConfig(), map_split_max_keyframes=90, map_split_overlap=20, seed=3)
    opts = cluster_options(cfg, incremental_options(cfg, keypoints_median=1600))
    assert (opts.clustering_options.leaf_max_num_images, opts.clustering_options.image_overlap) == (90, 20)
    assert opts.num_workers == opts.num_threads == cfg.num_threads == 2  # one thread per cluster
    inc = opts.incremental_options
    assert inc.random_seed == inc.mapper.random_seed == 3 and inc.mapper.abs_pose_min_num_inliers == 20
    assert inc.ba_global_frames_ratio == 1.1 and inc.ba_global_max_refinements == 5


def test_a_merge_bent_at_the_seam_misses_the_rtk_fixes_by_metres(tmp_path):
    """The check that keeps a model mapped in clusters: a similarity maps the keyframes onto their
    RTK-grade fixes within decimetres when the model is in one piece (drift only), by metres when
    the merge put one cluster in at the wrong scale and angle (seg-002's bent merge: 9.9 m);
    without 3 such fixes it cannot tell (None). Its limit: with RTK at the two ends only, a
    cluster merely turned at the seam keeps each end straight, and the similarity absorbs most of it."""
    import json

    import pycolmap

    from geoloc_studio.mapping.sfm import merged_model_residual_m

    n = 120  # keyframes 1.5 m apart along x; RTK at both ends, 4 m float fixes between
    fixes = np.stack([np.arange(n) * 1.5 + 530000.0, np.full(n, 180000.0), np.full(n, 12.0)], axis=1)
    rtk = (np.arange(n) < 15) | (np.arange(n) >= n - 15)

    def keyframes(rtk_mask):
        return {"camera": {}, "keyframes": [
            {"name": f"{k:05d}.jpg", "fix": {"x_m": x, "y_m": y, "z_m": z, "sigma_h_m": 0.02 if r else 4.0,
                                             "sigma_v_m": 0.04 if r else 8.0}}
            for k, ((x, y, z), r) in enumerate(zip(fixes, rtk_mask, strict=True))]}

    def model(centres):
        rec = pycolmap.Reconstruction()
        rec.add_camera_with_trivial_rig(pycolmap.Camera.create_from_model_name(1, "PINHOLE", 500.0, 640, 480))
        for k, c in enumerate(centres):
            rec.add_image_with_trivial_frame(pycolmap.Image(name=f"{k:05d}.jpg", camera_id=1, image_id=k + 1),
                                             pycolmap.Rigid3d(pycolmap.Rotation3d(), -c))
        return rec

    (tmp_path / "keyframes.json").write_text(json.dumps(keyframes(rtk)))
    local = fixes - fixes.mean(axis=0)
    turn = np.deg2rad(30.0)  # SfM's own frame: another scale, heading and origin
    rot = np.array([[np.cos(turn), -np.sin(turn), 0], [np.sin(turn), np.cos(turn), 0], [0, 0, 1]])
    drift = np.stack([np.zeros(n), 0.1 * np.sin(np.linspace(0, np.pi, n)), np.zeros(n)], axis=1)  # 0.1 m bulge
    whole = 0.05 * (local + drift) @ rot.T + [3.0, -1.0, 0.5]
    assert merged_model_residual_m(model(whole), tmp_path, 0.0, 0.02) < 0.15
    seam = n // 2

    def merged(scale, turn_deg):  # the first cluster in at another scale, turned about the seam's keyframe
        a = np.deg2rad(turn_deg)
        yaw = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        bent = local.copy()
        bent[:seam] = scale * (local[:seam] - local[seam]) @ yaw.T + local[seam]
        return model(0.05 * bent @ rot.T)

    check_m = SfmConfig().map_split_check_m
    assert merged_model_residual_m(merged(0.8, 5.0), tmp_path, 0.0, 0.02) > check_m
    assert merged_model_residual_m(merged(1.0, 2.0), tmp_path, 0.0, 0.02) < check_m  # the limit (docstring)
    (tmp_path / "keyframes.json").write_text(json.dumps(keyframes(np.arange(n) < 2)))  # 2 RTK fixes: no check
    assert merged_model_residual_m(model(whole), tmp_path, 0.0, 0.02) is None
