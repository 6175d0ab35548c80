"""The georef stage's final bundle adjustment (issue 13, item 2): a model that drifted
anisotropically (the street growing too wide towards the far end) is not put right by carrying
each point with its nearest keyframe; adjusting the real SfM observations with every keyframe's
refined centre as a prior re-triangulates the points where the corrected cameras see them."""

from __future__ import annotations

import numpy as np

from geoloc_studio.mapping.georef import GeorefConfig, final_bundle_adjustment
from geoloc_studio.mapping.stages import mark_done

F_PX, W_PX, H_PX = 400.0, 640, 480
# camera axes in the world for a car driving along +x: right = -y, down = -z, forward = +x
R_CW = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def _street(ws, seed: int = 0):
    """A 120 m straight street, facades at y = +-8 m, a keyframe every 1.5 m at 1.6 m height,
    written as the SfM model (``sfm/model``, its observations the true projections + 0.3 px noise)."""
    import pycolmap

    rng = np.random.default_rng(seed)
    centres = np.stack([np.arange(0.0, 120.0, 1.5), np.zeros(80), np.full(80, 1.6)], 1)
    n = 1500
    side = rng.choice([-1.0, 1.0], n)
    pts = np.stack([rng.uniform(5, 140, n), 8.0 * side, rng.uniform(1.0, 10.0, n)], 1)
    rec = pycolmap.Reconstruction()
    cam = pycolmap.Camera(model="PINHOLE", width=W_PX, height=H_PX, params=[F_PX, F_PX, W_PX / 2, H_PX / 2],
                          camera_id=1)
    rec.add_camera_with_trivial_rig(cam)
    obs = {}  # point -> [(image id, keypoint index)]
    names = []
    for i, c in enumerate(centres):
        pc = (pts - c) @ R_CW.T
        uv = F_PX * pc[:, :2] / pc[:, 2:3] + [W_PX / 2, H_PX / 2]
        seen = np.flatnonzero((pc[:, 2] > 2) & (pc[:, 2] < 40) & (uv[:, 0] > 0) & (uv[:, 0] < W_PX)
                              & (uv[:, 1] > 0) & (uv[:, 1] < H_PX))
        names.append(f"{i:04d}.jpg")
        img = pycolmap.Image(name=names[-1], keypoints=uv[seen] + rng.normal(0, 0.3, (len(seen), 2)), camera_id=1,
                             image_id=i + 1)
        rec.add_image_with_trivial_frame(img, pycolmap.Rigid3d(pycolmap.Rotation3d(R_CW), -R_CW @ c))
        for k, p in enumerate(seen):
            obs.setdefault(int(p), []).append((i + 1, k))
    keep = sorted(p for p, o in obs.items() if len(o) >= 3)
    for p in keep:
        rec.add_point3D(pts[p], pycolmap.Track([pycolmap.TrackElement(iid, k) for iid, k in obs[p]]))
    (ws / "sfm" / "model").mkdir(parents=True)
    rec.write_binary(str(ws / "sfm" / "model"))
    mark_done(ws, "sfm", "test", [], {})  # SfM without GNSS priors: the model is sfm/model
    return names, centres, pts[keep]


def test_final_bundle_adjustment_puts_the_facades_of_an_anisotropically_drifted_model_back(tmp_path):
    names, centres, truth = _street(tmp_path)
    rng = np.random.default_rng(1)
    refined = centres + rng.normal(0, 0.01, centres.shape)  # what the refinement along the route made of them
    world_rot = np.repeat(R_CW.T[None], len(names), axis=0)
    # the points as carried by their nearest keyframe: the street 6 % too wide at the far end
    carried = truth.copy()
    carried[:, 1] *= 1 + 0.06 * truth[:, 0] / 120.0
    sigma = np.full((len(names), 3), 0.02)
    far = truth[:, 0] > 90
    assert np.median(np.abs(carried[far, 1]) - 8.0) > 0.35
    out = final_bundle_adjustment(tmp_path, names, refined, world_rot, carried, sigma, np.arange(len(names)),
                                  GeorefConfig())
    assert out is not None
    new_centres, new_rot, points, errors, info = out
    assert info["applied"] and info["priors"] == len(names)
    # the cameras keep to their priors; the points go back to the facades they were seen on
    assert np.abs(new_centres - refined).max() < 0.06
    assert np.allclose(new_rot, world_rot, atol=2e-3)
    assert np.median(np.abs(np.abs(points[far, 1]) - 8.0)) < 0.03
    assert np.median(np.linalg.norm(points - truth, axis=1)) < 0.05
    assert np.median(errors) < 0.6 and info["reprojection_error_px_after"] < info["reprojection_error_px_before"]
    # seeded, one thread: the same inputs give the same model
    again = final_bundle_adjustment(tmp_path, names, refined, world_rot, carried, sigma, np.arange(len(names)),
                                    GeorefConfig())
    assert np.array_equal(again[2], points) and np.array_equal(again[0], new_centres)


def test_final_bundle_adjustment_needs_the_sfm_model(tmp_path):
    (tmp_path / "sfm").mkdir()
    mark_done(tmp_path, "sfm", "test", [], {})
    assert final_bundle_adjustment(tmp_path, ["a.jpg"], np.zeros((1, 3)), np.eye(3)[None], np.zeros((0, 3)),
                                   np.full((1, 3), 0.02), np.arange(1), GeorefConfig()) is None
