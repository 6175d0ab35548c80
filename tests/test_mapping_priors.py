"""Along-track accuracy in a uniform canyon with RTK only at its two open ends (issue 13, item 2):
SfM's last bundle adjustment takes every keyframe's GNSS position as a prior weighted by the
fix's own covariance (2 cm RTK at the ends, 4 m float inside), and the keyframes land closer to
the truth than with the similarity + refinement alone. A real build (pycolmap + open3d) on a
small generated canyon; the second build reuses the first's SIFT, matches and model."""

from __future__ import annotations

import numpy as np
import pytest

from geoloc_studio.mapping.build import BuildConfig, BuildInputs, build_map
from geoloc_studio.mapping.keyframes import KeyframeConfig
from geoloc_studio.mapping.mappack import MapPack
from geoloc_studio.mapping.relocalise import reference_positions
from geoloc_studio.mapping.sfm import SfmConfig
from geoloc_studio.mapping.stages import read_marker
from mapping_fixtures import CAMERA, Canyon, canyon_drive

pytestmark = pytest.mark.slow


def _keyframe_errors(pack_dir, truth) -> tuple[float, float]:
    """(RMSE of the keyframe centres vs truth, RMS of its along-street part)."""
    kf = MapPack.open(pack_dir).keyframes()
    ref = reference_positions(kf["stamps_s"], truth)
    d = kf["centres_m"] - ref
    order = np.argsort(kf["stamps_s"])
    t = np.gradient(ref[order, :2], axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    along = (d[order, :2] * t).sum(1)
    return float(np.sqrt(np.mean((d ** 2).sum(1)))), float(np.sqrt(np.mean(along ** 2)))


@pytest.fixture(scope="module")
def canyon_builds(tmp_path_factory):
    root = tmp_path_factory.mktemp("canyon")
    canyon = Canyon(length_m=110.0, open_m=25.0, bearing_deg=-35.0, seed=5)
    frames, fixes, truth = canyon_drive(canyon, step_m=1.2, lateral_m=-1.6, seed=2)
    # the route along the street centre; route chainage = local x + 50
    local = np.array([[x, 0.0, 0.0] for x in np.arange(-50.0, canyon.length_m + 50.0 + 1e-9, 10.0)])
    route_xy = canyon.to_world(local)[:, :2]
    route_chain = local[:, 0] + 50.0
    inputs = BuildInputs("seg-c", 50.0 + canyon.open_m, 50.0 + canyon.length_m - canyon.open_m, 5.0, "EPSG:27700",
                         route_xy, route_chain, {"name": "mapping", "path": "drives/mapping.mcap", "sha256": "1" * 64},
                         lambda: (frames, fixes, CAMERA))
    few = {"max_num_features": 1500}
    kcfg = KeyframeConfig(spacing_m=1.2)
    without = build_map(inputs, root / "ws", root / "pack-without",
                        BuildConfig(keyframes=kcfg, sfm=SfmConfig(pose_priors=False, **few)))
    err_without = _keyframe_errors(root / "pack-without", truth)
    model_marker = (root / "ws" / "sfm_map.done.json").stat().st_mtime_ns
    with_priors = build_map(inputs, root / "ws", root / "pack-with", BuildConfig(keyframes=kcfg, sfm=SfmConfig(**few)))
    err_with = _keyframe_errors(root / "pack-with", truth)
    return {"root": root, "without": without, "with": with_priors, "err_without": err_without, "err_with": err_with,
            "model_kept": (root / "ws" / "sfm_map.done.json").stat().st_mtime_ns == model_marker}


def test_gnss_priors_in_bundle_adjustment_fix_the_along_track_drift(canyon_builds):
    rmse_without, along_without = canyon_builds["err_without"]
    rmse_with, along_with = canyon_builds["err_with"]
    # Today's build (similarity + refinement along the route) leaves the SfM scale drift along the
    # street between the RTK ends: 0.035 m along-track RMS on this canyon (0.042 m RMSE); the
    # priors spread the ends' scale through the model: 0.017 m (0.028 m).
    assert along_without > 0.025, canyon_builds["err_without"]
    assert along_with <= 0.025, canyon_builds["err_with"]
    assert along_with <= 0.6 * along_without
    assert rmse_with <= 0.06 and rmse_with < rmse_without


def test_turning_the_priors_on_reruns_sfm_from_its_model_only(canyon_builds):
    res, ws = canyon_builds["with"], canyon_builds["root"] / "ws"
    assert res.skipped == ["keyframes"]  # a changed SfM setting reruns sfm and everything after it ...
    assert canyon_builds["model_kept"]  # ... from the stored model (SIFT, matches, mapping not redone)
    assert read_marker(ws, "sfm_priors")["info"]["priors"] > 0
    info = res.info["sfm"]["pose_priors"]
    assert info["priors"] == res.info["sfm"]["registered"]  # every keyframe has a fix with a sigma
    assert 0 < info["priors_sigma_h_le_0.1m"] < info["priors"]  # RTK at the ends only
    assert MapPack.open(canyon_builds["root"] / "pack-with").manifest["build_settings"]["sfm"]["pose_priors"] is True


def test_priors_carry_each_fix_covariance_and_skip_fixes_without_one(tmp_path):
    import json

    from geoloc_studio.mapping.sfm import keyframe_priors

    def fix(x, sh, sv):
        return {"x_m": x, "y_m": 2.0, "z_m": 11.5, "status": 2 if sh and sh < 0.1 else 0, "sigma_h_m": sh,
                "sigma_v_m": sv, "gap_s": 0.05, "gap_flagged": False, "velocity_m_s": [8.0, 0, 0], "interpolated": True}

    kfs = [{"name": "00000.jpg", "fix": fix(530000.0, 0.01, 0.04)}, {"name": "00001.jpg", "fix": fix(530001.0, 4.0, None)},
           {"name": "00002.jpg", "fix": fix(530002.0, None, None)}, {"name": "00003.jpg", "fix": None}]
    (tmp_path / "keyframes.json").write_text(json.dumps({"camera": {}, "keyframes": kfs}))
    priors, origin = keyframe_priors(tmp_path, antenna_above_camera_m=-0.1, sigma_floor_m=0.02)
    assert sorted(priors) == ["00000.jpg", "00001.jpg"]  # no sigma, no honest weight: no prior
    assert origin.tolist() == [530001.0, 2.0, 12.0]  # the mean fix (lever arm taken off), whole metres
    pos, cov = priors["00000.jpg"]
    assert np.allclose(pos, [-1.0, 0.0, -0.4]) and np.allclose(np.diag(cov), [0.02 ** 2, 0.02 ** 2, 0.04 ** 2])
    assert np.allclose(np.diag(priors["00001.jpg"][1]), [16.0, 16.0, 64.0])  # float: its 4 m, vertical 2x
