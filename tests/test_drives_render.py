"""The sample-drive renderer: deterministic, world-anchored texture, OpenCV camera convention, SIFT-rich."""

from __future__ import annotations

import numpy as np
import pytest

from geoloc_samples.render import Lighting, StreetScene, box_street_buildings, cam_from_world, demo_scene, sift_count


@pytest.fixture(scope="module")
def scene():
    return demo_scene(seed=1)[0]


def test_deterministic_and_rebuilt_scene_identical(scene):
    a = scene.render(position_m=(-1.5, 40.0, 1.6), yaw_deg=0.0, lighting=Lighting.noon())
    b = scene.render(position_m=(-1.5, 40.0, 1.6), yaw_deg=0.0, lighting=Lighting.noon())
    assert a.shape == (480, 640, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    buildings, route = box_street_buildings(seed=1)
    other = StreetScene.from_buildings(buildings, 0.0, route, scene.vehicles, seed=1)
    c = other.render(position_m=(-1.5, 40.0, 1.6), yaw_deg=0.0, lighting=Lighting.noon())
    assert np.array_equal(a, c)


def test_camera_convention(scene):
    """OpenCV axes: x right, y down, z forward; yaw clockwise from north."""
    T = cam_from_world((10.0, 20.0, 1.6), yaw_deg=90.0)  # looking east
    R, t = T[:3, :3], T[:3, 3]
    assert R @ np.array([1.0, 0, 0]) == pytest.approx([0, 0, 1])  # east is forward
    assert R @ np.array([0, -1.0, 0]) == pytest.approx([1, 0, 0])  # south is right
    assert R @ np.array([0, 0, -1.0]) == pytest.approx([0, 1, 0])  # down is down
    assert -R.T @ t == pytest.approx([10.0, 20.0, 1.6])
    # looking straight down the street, the image's lower half is ground, the top centre is sky
    img = scene.render(position_m=(-1.5, 40.0, 1.6), yaw_deg=0.0, lighting=Lighting.overcast(), auto_exposure=None)
    sky = img[5:30, 300:340].astype(float)
    road = img[440:470, 300:340].astype(float)
    assert sky[..., 2].mean() > sky[..., 0].mean() and sky.mean() > road.mean() + 40


def test_texture_is_anchored_to_the_world(scene):
    """A wall point keeps its colour when the camera moves (lighting without shadows or auto gain)."""
    light = Lighting.overcast()
    pos1, pos2 = np.array([-1.5, 40.0, 1.6]), np.array([0.5, 46.0, 1.6])
    img1 = scene.render(position_m=pos1, yaw_deg=60.0, lighting=light, auto_exposure=None).astype(float)
    img2 = scene.render(position_m=pos2, yaw_deg=55.0, lighting=light, auto_exposure=None).astype(float)
    # hit points of a patch of pixels of the first view, reprojected into the second
    T1, T2 = cam_from_world(pos1, 60.0), cam_from_world(pos2, 55.0)
    u, v = np.meshgrid(np.arange(200, 440, 8) + 0.5, np.arange(120, 300, 8) + 0.5)
    d = np.stack([(u - 320) / 525, (v - 240) / 525, np.ones_like(u)], -1).reshape(-1, 3) @ T1[:3, :3]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    dist = scene.free_distance(np.broadcast_to(pos1, d.shape), d, 200.0)
    P = pos1 + d * dist[:, None]
    pc = P @ T2[:3, :3].T + T2[:3, 3]
    uv2 = pc[:, :2] / pc[:, 2:] * 525 + [320, 240]
    back = np.linalg.norm(pos2 - P, axis=1)
    d2 = (P - pos2) / back[:, None]
    visible = np.abs(scene.free_distance(np.broadcast_to(pos2, d2.shape), d2, 200.0) - back) < 0.05
    ok = visible & (dist < 60) & (uv2[:, 0] > 1) & (uv2[:, 0] < 638) & (uv2[:, 1] > 1) & (uv2[:, 1] < 478)
    assert ok.sum() > 200
    c1 = img1[(v.ravel()[ok]).astype(int), (u.ravel()[ok]).astype(int)]
    c2 = img2[np.round(uv2[ok, 1] - 0.5).astype(int), np.round(uv2[ok, 0] - 0.5).astype(int)]
    err = np.abs(c1 - c2).mean(axis=1)
    assert np.median(err) < 12.0  # same surface, same colour (pixel rounding and fine texture aside)
    assert np.corrcoef(c1.mean(1), c2.mean(1))[0, 1] > 0.8


def test_sift_finds_features(scene):
    img = scene.render(position_m=(-1.5, 40.0, 1.6), yaw_deg=0.0, lighting=Lighting.noon(), noise_seed=1)
    assert sift_count(img) > 1000


def test_tiled_route_lookup_agrees_with_the_exact_nearest_sample(scene):
    """The ground texture's nearest route sample comes from cached 0.5 m tiles, refined among
    neighbours: it must be the exact nearest (k-d tree), so kerbs and markings do not move."""
    rng = np.random.default_rng(4)
    route = scene._route
    j_ref = rng.integers(0, len(route["s"]), 4000)
    xy = np.stack([route["x"][j_ref], route["y"][j_ref]], 1) + rng.uniform(-25, 25, (4000, 2))
    x, y = xy[:, 0].astype(np.float32), xy[:, 1].astype(np.float32)
    dist, exact = route["tree"].query(np.stack([x, y], 1).astype(float), k=1)
    j, dx, dy = scene._nearest_route_sample(x, y)
    near = dist < 40.0
    assert near.all() and (j == exact).mean() > 0.999
    assert np.hypot(dx, dy) == pytest.approx(dist, abs=1e-3)
    _j, dx2, _dy = scene._nearest_route_sample(x + 1000.0, y)  # 1 km away from the street
    assert (np.abs(dx2) > 1e5).all()  # no sample within 40 m
