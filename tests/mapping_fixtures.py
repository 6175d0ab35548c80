"""A tiny real street for the mapping tests: textured building blocks either side of a straight
road, ray-cast with open3d, a forward-looking level camera, and GNSS fixes good in the margins
and bad in between (fixed seeds)."""

from __future__ import annotations

import math

import numpy as np

from geoloc_studio.mapping.frames import Camera, Frame, GnssFix

ORIGIN_M = np.array([530000.0, 180000.0, 10.0])  # British National Grid, street start
CAMERA = Camera(480, 360, 400.0, 400.0, 240.0, 180.0)
CAMERA_HEIGHT_M = 1.6


def _hash(ix, iy, iz, salt):
    h = (ix * 73856093) ^ (iy * 19349663) ^ (iz * 83492791) ^ (salt * 2654435761)
    h = (h ^ (h >> 13)) * 1274126177
    return ((h ^ (h >> 16)) & 0xFFFF) / 65535.0


def _texture(p: np.ndarray, normal: np.ndarray, block: np.ndarray) -> np.ndarray:
    """Blocky multi-scale random colours keyed on the surface point: unique, SIFT-friendly."""
    out = np.zeros((len(p), 3))
    for scale, weight in ((0.5, 0.4), (1.5, 0.4), (4.0, 0.2)):
        q = np.floor(p / scale).astype(np.int64)
        for c in range(3):
            out[:, c] += weight * _hash(q[:, 0], q[:, 1], q[:, 2], block * 7 + c + int(scale * 10))
    shade = 0.55 + 0.45 * np.abs(normal @ np.array([0.3, 0.5, 0.8]))
    return np.clip(out * shade[:, None] * 255, 0, 255)


class Street:
    """Building blocks along both sides of a street on the local x axis (y = 0 centre)."""

    def __init__(self, length_m: float = 70.0, half_width_m: float = 7.0, seed: int = 0):
        import open3d as o3d

        rng = np.random.default_rng(seed)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.block_of_geometry: list[int] = []
        block = 0
        for side in (-1, 1):
            x = -25.0
            while x < length_m + 25:
                w = rng.uniform(6, 14)
                depth = rng.uniform(8, 12)
                h = rng.uniform(7, 18)
                y0 = side * (half_width_m + rng.uniform(0, 1.5))
                box = o3d.geometry.TriangleMesh.create_box(w - 0.6, depth, h)
                box.translate([x, y0 if side > 0 else y0 - depth, 0.0])
                self._add(box, block)
                block += 1
                x += w
        ground = o3d.geometry.TriangleMesh.create_box(length_m + 80, 60, 0.1)
        ground.translate([-40, -30, -0.1])
        self._add(ground, block)

    def _add(self, mesh, block: int) -> None:
        import open3d as o3d

        gid = self.scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
        assert gid == len(self.block_of_geometry)
        self.block_of_geometry.append(block)

    def render(self, centre_local_m: np.ndarray, world_from_cam: np.ndarray, camera: Camera = CAMERA) -> np.ndarray:
        """RGB uint8 image of the street from a camera at ``centre_local_m``."""
        import open3d as o3d

        u, v = np.meshgrid(np.arange(camera.width_px) + 0.5, np.arange(camera.height_px) + 0.5)
        d_cam = np.stack([(u - camera.cx_px) / camera.fx_px, (v - camera.cy_px) / camera.fy_px, np.ones_like(u)], -1)
        d = d_cam.reshape(-1, 3) @ world_from_cam.T
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        rays = np.hstack([np.broadcast_to(centre_local_m, d.shape), d]).astype(np.float32)
        ans = self.scene.cast_rays(o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy()
        hit = np.isfinite(t)
        gid = ans["geometry_ids"].numpy().astype(np.int64)
        normals = ans["primitive_normals"].numpy()
        img = np.tile(np.array([170.0, 200.0, 235.0]), (len(t), 1))  # sky
        p = centre_local_m + d[hit] * t[hit, None]
        blocks = np.array(self.block_of_geometry)[np.minimum(gid[hit], len(self.block_of_geometry) - 1)]
        img[hit] = _texture(p, normals[hit], blocks)
        return img.reshape(camera.height_px, camera.width_px, 3).astype(np.uint8)


def level_rotation(heading_rad: float, pitch_down_rad: float = 0.05) -> np.ndarray:
    """world_from_cam of a level camera looking along ``heading_rad`` (from local +x, CCW)."""
    fwd = np.array([math.cos(heading_rad) * math.cos(pitch_down_rad), math.sin(heading_rad) * math.cos(pitch_down_rad),
                    -math.sin(pitch_down_rad)])
    right = np.array([math.sin(heading_rad), -math.cos(heading_rad), 0.0])
    down = np.cross(fwd, right)
    return np.stack([right, down, fwd], axis=1)


def make_drive(street: Street, start_m: float, end_m: float, step_m: float, lateral_m: float = -1.8,
               good_until_m: float = 10.0, good_from_m: float | None = None, rate_hz: float = 10.0,
               speed_mps: float = 5.0, seed: int = 0, camera: Camera = CAMERA):
    """Frames every ``step_m`` along the street, their true poses, and GNSS fixes at every frame:
    RTK-good before ``good_until_m`` and after ``good_from_m``, degraded (large sigma, biased)
    in between. Returns (frames, fixes, truth) with truth rows (stamp_s, x, y, z) in BNG."""
    rng = np.random.default_rng(seed)
    s = np.arange(start_m, end_m + 1e-9, step_m)
    frames, fixes, truth = [], [], []
    good_from_m = end_m - 10.0 if good_from_m is None else good_from_m
    for i, x in enumerate(s):
        stamp = 1000.0 + x / speed_mps
        y = lateral_m + 0.15 * math.sin(x / 9.0)
        centre = np.array([x, y, CAMERA_HEIGHT_M])
        heading = math.atan2(0.15 / 9.0 * math.cos(x / 9.0), 1.0)
        frames.append(Frame(stamp_s=stamp, data=street.render(centre, level_rotation(heading), camera)))
        world = ORIGIN_M + centre
        truth.append([stamp, *world])
        good = x <= good_until_m or x >= good_from_m
        if good:
            fix = world + rng.normal(scale=[0.02, 0.02, 0.04])
            fixes.append(GnssFix(stamp, *fix, status=2, sigma_h_m=0.02, sigma_v_m=0.04))
        else:
            fix = world + np.array([2.5, -3.0, 4.0]) + rng.normal(scale=1.5, size=3)
            fixes.append(GnssFix(stamp, *fix, status=0, sigma_h_m=4.0, sigma_v_m=8.0))
    route_xy = ORIGIN_M[:2] + np.array([[-30.0, 0.0], [200.0, 0.0]])
    route_chain = np.array([0.0, 230.0])  # chainage = local x + 30
    return frames, fixes, np.array(truth), route_xy, route_chain
