"""The relocalisation prior: the tighter of the last pose (widening with its age) and the
nearest fix that has a position (widening with its sigma); no-fix epochs are never priors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geoloc_studio.mapping.relocalise import RelocConfig, prior_for

CFG = RelocConfig(search_radius_m=35.0, max_speed_m_s=15.0, max_search_radius_m=150.0)


def test_recent_pose_beats_a_poor_fix():
    fix_t, fix_xy, sig = np.array([100.0]), np.array([[10.0, 0.0]]), np.array([4.0])
    prior, r = prior_for(100.2, (100.0, np.array([1.0, 2.0, 3.0])), fix_t, fix_xy, sig, CFG)
    assert prior.tolist() == [1.0, 2.0] and r == pytest.approx(35.0 + 15.0 * 0.2)


def test_rtk_fix_beats_an_old_pose_and_radius_grows_with_age():
    fix_t, fix_xy, sig = np.array([110.0]), np.array([[50.0, 5.0]]), np.array([0.02])
    prior, r = prior_for(110.0, (100.0, np.array([1.0, 2.0, 3.0])), fix_t, fix_xy, sig, CFG)
    assert prior.tolist() == [50.0, 5.0] and r == pytest.approx(35.06)
    # no fix near in time: the old pose with a radius grown by 15 m/s x 5 s
    prior, r = prior_for(105.0, (100.0, np.array([1.0, 2.0, 3.0])), np.zeros(0), np.zeros((0, 2)), np.zeros(0), CFG)
    assert prior.tolist() == [1.0, 2.0] and r == pytest.approx(110.0)


def test_no_usable_prior_searches_everything():
    assert prior_for(100.0, None, np.zeros(0), np.zeros((0, 2)), np.zeros(0), CFG) == (None, math.inf)
    # a pose 20 s old would need a 335 m radius: the whole pack instead
    assert prior_for(120.0, (100.0, np.zeros(3)), np.zeros(0), np.zeros((0, 2)), np.zeros(0), CFG) == (None, math.inf)


# --- accepting a pose: its own uncertainty, the drive's motion and GNSS ---------------------------

def _look(points_cam: np.ndarray, rng) -> np.ndarray:
    """What a camera at the origin looking down +z sees of the points, with 1 px noise."""
    fx = fy = 400.0
    uv = np.stack([fx * points_cam[:, 0] / points_cam[:, 2] + 240, fy * points_cam[:, 1] / points_cam[:, 2] + 180], 1)
    return uv + rng.normal(scale=1.0, size=uv.shape)


def test_position_sigma_predicts_the_spread_of_real_pnp():
    """The centre's 1-sigma from the inliers' geometry is what pycolmap's PnP scatters by over
    noise draws, and it grows when the points are few and far (a view into a square)."""
    import pycolmap

    from geoloc_studio.mapping.relocalise import position_sigma_m

    rng = np.random.default_rng(1)
    cam = pycolmap.Camera(model="PINHOLE", width=480, height=360, params=[400.0, 400.0, 240.0, 180.0])
    sigmas = {}
    for label, n, depth in (("near", 200, (5.0, 15.0)), ("far", 30, (35.0, 45.0))):
        z = rng.uniform(*depth, n)
        pts = np.stack([rng.uniform(-0.5, 0.5, n) * z, rng.uniform(-0.35, 0.35, n) * z, z], 1)
        centres = []
        for _ in range(40):
            uv = _look(pts, rng)
            ans = pycolmap.estimate_and_refine_absolute_pose(uv, pts, cam)
            centres.append(np.asarray(ans["cam_from_world"].inverse().translation))
            last = (ans, uv)
        ans, uv = last
        cfw = ans["cam_from_world"]
        predicted = position_sigma_m(cfw.rotation.matrix(), np.asarray(cfw.translation), uv, pts, [400, 400, 240, 180])
        spread = float(np.sqrt(np.linalg.eigvalsh(np.cov(np.array(centres).T))[-1]))
        assert 0.6 * spread < predicted < 1.6 * spread, (label, predicted, spread)
        sigmas[label] = predicted
    assert sigmas["far"] > 0.1 > 5 * sigmas["near"], sigmas


def test_motion_check_rejects_a_jump_and_accepts_the_track():
    from geoloc_studio.mapping.frames import GnssFix
    from geoloc_studio.mapping.relocalise import MotionCheck, RelocConfig

    stamps = np.arange(10) * 0.25
    truth = np.stack([8.0 * stamps, np.zeros(10), np.full(10, 1.6)], 1)  # 8 m/s along x
    # 4 m float fixes inside: they check nothing; the RTK fix at frame 9 does
    fixes = [GnssFix(t, *(p + np.array([3.0, 0, 0])), status=0, sigma_h_m=4.0, sigma_v_m=6.0) for t, p in zip(stamps[:8], truth)]
    fixes += [GnssFix(t, *p, status=2, sigma_h_m=0.02, sigma_v_m=0.04) for t, p in zip(stamps[8:], truth[8:])]
    check = MotionCheck(stamps, fixes, RelocConfig())
    assert check(0, truth[0] + [1.5, 0, 0]) == ""  # nothing to compare with yet (float fix only)
    check.accept(stamps[0], truth[0])
    # one pose: only the speed bounds the next (15 m/s x 0.25 s + 0.5 m from it; truth is 2 m on)
    assert check(1, truth[1] + [2.0, 0, 0]) == ""
    assert check(1, truth[1] + [2.5, 0, 0]) == "motion"
    for i in (1, 2, 3, 4):
        check.accept(stamps[i], truth[i] + [0.05 * (-1) ** i, 0.03, 0])
    assert check(5, truth[5] + [0.3, 0.1, 0]) == ""
    assert check(5, truth[5] + [1.7, 0, 0]) == "motion"  # the canyon's wrong poses were 1.7-7.7 m off
    assert check(5, truth[5] + [0, 1.2, 0]) == "motion"
    # an old track checks nothing (2 s): a wrong pose accepted once cannot lock out the rest
    assert check.expected(stamps[4] + 2.5) is None
    check.track.clear()
    assert check(9, truth[9] + [0.6, 0, 0]) == "gnss"
    assert check(9, truth[9] + [0.2, 0, 0]) == ""


def test_opencv_sift_matches_the_maps_colmap_descriptors():
    """The query extractor's keypoints and descriptors are those COLMAP stores: on the same
    image, co-located keypoints carry nearly the same bytes (random pairs are ~8x farther)."""
    import pycolmap

    from geoloc_studio.mapping.relocalise import Relocaliser
    from mapping_fixtures import CAMERA, Street, level_rotation

    street = Street(length_m=30)
    img = street.render(np.array([10.0, -1.8, 1.6]), level_rotation(0.0), CAMERA)
    import cv2

    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    opts = pycolmap.FeatureExtractionOptions(num_threads=1, use_gpu=False)
    kp, desc = pycolmap.FeatureExtractor.create(opts, pycolmap.Device.cpu).extract_from_uint8_array(grey)
    col_xy = np.array([(k.x, k.y) for k in kp])
    col_d = np.asarray(desc.data, np.uint8).astype(float)
    loc = Relocaliser.__new__(Relocaliser)
    loc.config, loc.query_scale = RelocConfig(), 1.0
    loc._cv_sift = cv2.SIFT_create(nfeatures=4000, contrastThreshold=loc.config.contrast_threshold)
    xy, d = loc._extract(grey)
    again = loc._extract(grey)  # OpenCV's threads do not change the keypoints or their order
    assert np.array_equal(xy, again[0]) and np.array_equal(d, again[1])
    dist = np.linalg.norm(col_xy[:, None] - xy[None], axis=2)
    j = dist.argmin(1)
    same = dist[np.arange(len(col_xy)), j] < 0.5
    assert same.sum() > 0.3 * len(col_xy)
    near = np.median(np.linalg.norm(col_d[same] - d[j[same]], axis=1))
    rand = np.median(np.linalg.norm(col_d[same] - d[np.random.default_rng(0).permutation(j[same])], axis=1))
    assert near < rand / 5
    # at half resolution the keypoints come back in full-resolution pixels, on COLMAP's coarser ones
    half, _ = loc._extract(grey, 0.5)
    dist = np.linalg.norm(half[:, None] - col_xy[None], axis=2).min(axis=1)
    assert len(half) < 0.6 * len(xy) and np.mean(dist < 1.0) > 0.5


def test_ratio_matches_are_opencvs_brute_force_2nn():
    import cv2

    from geoloc_studio.mapping.relocalise import ratio_matches

    rng = np.random.default_rng(0)
    train = (rng.normal(size=(1500, 32)) * 20).astype(np.float32)
    query = np.concatenate([train[:600] + rng.normal(size=(600, 32)).astype(np.float32) * 6,
                            (rng.normal(size=(700, 32)) * 20).astype(np.float32)])
    knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(query, train, k=2)
    expected = sorted((a.queryIdx, a.trainIdx) for a, b in knn if a.distance < 0.85 * b.distance)
    qi, mi = ratio_matches(query, train, (train ** 2).sum(axis=1), 0.85, block=256)
    assert sorted(zip(qi.tolist(), mi.tolist())) == expected
    assert 500 < len(expected) < 700  # the true pairs pass, the random queries mostly not


# --- speed: tracking between SIFT placements, a coarser first try ------------------------------

@pytest.fixture(scope="module")
def true_street_pack(tmp_path_factory):
    """A pack of the test street whose points are where the mapping frames' SIFT keypoints truly
    lie (each keypoint's ray cast into the scene; OpenCV SIFT as relocalisation extracts it), and
    a QA drive in another lane: (pack, frames, fixes, truth)."""
    return _true_street_pack(tmp_path_factory, first_octave=-1)


@pytest.fixture(scope="module")
def octave0_street_pack(tmp_path_factory):
    """The same, its keypoints from SIFT without the doubled image (a map built with
    ``SfmConfig.sift_first_octave = 0``), and its manifest says so."""
    return _true_street_pack(tmp_path_factory, first_octave=0)


def _true_street_pack(tmp_path_factory, first_octave: int):
    import cv2
    import open3d as o3d

    from geoloc_studio.mapping.frames import Camera
    from geoloc_studio.mapping.mappack import DescriptorCodec, MapContent, MapPack, write_map_pack
    from geoloc_studio.mapping.relocalise import Relocaliser
    from mapping_fixtures import CAMERA, ORIGIN_M, Street, level_rotation, make_drive

    street = Street(length_m=40)
    loc = Relocaliser.__new__(Relocaliser)
    loc.config = RelocConfig()
    loc._cv_sift = cv2.SIFT_create(nfeatures=4000, contrastThreshold=loc.config.contrast_threshold)
    pts, descs, centres = [], [], []
    rot = level_rotation(0.0)
    for x in np.arange(0.0, 34.0, 3.0):
        centre = np.array([x, -1.8, 1.6])
        xy, d = loc._extract(cv2.cvtColor(street.render(centre, rot, CAMERA), cv2.COLOR_RGB2GRAY),
                             2.0 ** -(first_octave + 1))
        ray = np.stack([(xy[:, 0] - CAMERA.cx_px) / CAMERA.fx_px, (xy[:, 1] - CAMERA.cy_px) / CAMERA.fy_px,
                        np.ones(len(xy))], 1) @ rot.T
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        hit = street.scene.cast_rays(o3d.core.Tensor(np.hstack([np.broadcast_to(centre, ray.shape), ray])
                                                     .astype(np.float32)))["t_hit"].numpy()
        ok = np.isfinite(hit) & (hit < 60)
        pts.append(centre + ray[ok] * hit[ok, None] + ORIGIN_M)
        descs.append(d[ok])
        centres.append(centre + ORIGIN_M)
    pts, descs, k = np.concatenate(pts), np.concatenate(descs), len(centres)
    codec = DescriptorCodec.fit(descs, 32)
    dest = tmp_path_factory.mktemp("pack") / "seg-t"
    write_map_pack(MapContent(
        segment={"id": "seg-t", "start_m": 30.0, "end_m": 60.0, "margin_m": 5.0}, crs="EPSG:27700", points_m=pts,
        colors=np.zeros((len(pts), 3), np.uint8), observations=np.full(len(pts), 3), descriptors=codec.encode(descs),
        codec=codec, keyframe_names=[f"{i:05d}.jpg" for i in range(k)], keyframe_stamps_s=np.arange(k, dtype=float),
        keyframe_chainage_m=np.arange(k) * 3.0 + 30, keyframe_centres_m=np.array(centres),
        keyframe_quat_xyzw=np.tile([0.5, -0.5, 0.5, -0.5], (k, 1)), camera=Camera(**vars(CAMERA)),
        source_drive={"name": "mapping", "path": "drives/mapping.mcap", "sha256": "ab" * 32},
        build_settings={"sfm": {"sift_first_octave": first_octave}}), dest)
    pack = MapPack.open(dest)
    frames, fixes, truth, _, _ = make_drive(street, 2.0, 24.0, 1.0, lateral_m=-0.6, seed=5)
    return pack, frames, fixes, truth


def test_tracking_places_frames_between_sift_and_says_so(true_street_pack):
    from geoloc_studio.mapping.relocalise import relocalise_frames

    pack, frames, fixes, truth = true_street_pack
    sift_only, s0 = relocalise_frames(pack, frames, fixes, truth, RelocConfig(track_every=0))
    tracked, s1 = relocalise_frames(pack, frames, fixes, truth, RelocConfig(track_every=3))
    assert s0.success_rate == 1.0 and s0.placed_by == {"sift": len(frames)}
    assert all(r.placed_by == "sift" for r in sift_only)
    how = [r.placed_by for r in tracked]
    assert s1.success_rate == 1.0 and s1.placed_by == {"sift": how.count("sift"), "tracked": how.count("tracked")}
    assert how.count("tracked") >= len(frames) // 2
    # SIFT again at least every third frame: never three tracked in a row
    assert "tracked,tracked,tracked" not in ",".join(how)
    # tracked poses rest on the same map points: as good as SIFT's against this exact map
    err_t = np.array([r.error_m for r in tracked if r.placed_by == "tracked"])
    err_s = np.array([r.error_m for r in sift_only])
    assert np.all(err_t < 0.1) and np.median(err_t) < 2 * np.median(err_s) + 0.01
    assert s1.ms_by_step["track"] > 0 and s0.ms_by_step["track"] == 0


def test_a_coarse_first_try_falls_back_to_full_resolution(true_street_pack):
    from geoloc_studio.mapping.relocalise import Relocaliser

    pack, frames, _, _ = true_street_pack
    img = frames[5].rgb()
    prior = np.array([530007.0, 179999.4])
    n_half = Relocaliser(pack, RelocConfig(query_scale=0.5, full_resolution_retry=False)).locate(img, prior).inliers
    n_full = Relocaliser(pack, RelocConfig(query_scale=1.0)).locate(img, prior).inliers
    assert n_half < n_full
    need = (n_half + n_full) // 2  # a frame the half-resolution try does not place
    alone = Relocaliser(pack, RelocConfig(query_scale=0.5, full_resolution_retry=False, min_inliers=need)).locate(img, prior)
    retried = Relocaliser(pack, RelocConfig(query_scale=0.5, min_inliers=need)).locate(img, prior)
    assert not alone.ok and retried.ok and retried.inliers == n_full


def test_an_octave_0_map_is_queried_at_its_own_scale(true_street_pack, octave0_street_pack):
    """A map without the finest SIFT scale (first octave 0) is queried without it: the query's
    finer keypoints have nothing to match there and crowd out the rest (docs/mapping.md: the
    octave-0 canyons' last QA frames), and SIFT on a quarter of the pixels is faster."""
    from geoloc_studio.mapping.relocalise import Relocaliser, relocalise_frames

    pack0, frames, fixes, truth = octave0_street_pack
    assert Relocaliser(pack0).query_scale == 0.5
    assert Relocaliser(true_street_pack[0]).query_scale == 1.0  # COLMAP's default octave -1: as before
    assert Relocaliser(pack0, RelocConfig(query_scale=1.0)).query_scale == 1.0  # a setting still wins
    own, s_own = relocalise_frames(pack0, frames, fixes, truth, RelocConfig(track_every=0))
    full, s_full = relocalise_frames(pack0, frames, fixes, truth,
                                     RelocConfig(track_every=0, query_scale=1.0, full_resolution_retry=False))
    assert s_own.success_rate >= s_full.success_rate and s_own.median_error_m < 0.1
    # the share of matches that PnP keeps is higher at the map's own scale
    ratio = [np.median([r.inliers / max(r.matches, 1) for r in rs]) for rs in (own, full)]
    assert ratio[0] > ratio[1]
    assert s_own.ms_by_step["extract"] < s_full.ms_by_step["extract"]
