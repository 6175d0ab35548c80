"""Georeferencing on synthetic camera centres with noisy, partly bad GNSS fixes."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from geoloc_studio.mapping.georef import GeorefConfig, GeorefError, Similarity, _axis_rotation, estimate_georef, umeyama


def level_camera_rotations(headings_rad: np.ndarray) -> np.ndarray:
    """world_from_cam rotations of a level camera looking along each heading (COLMAP axes:
    x right, y down, z forward; world z up)."""
    rots = []
    for h in headings_rad:
        fwd = np.array([math.cos(h), math.sin(h), 0.0])
        down = np.array([0.0, 0.0, -1.0])
        right = np.cross(down, fwd)
        rots.append(np.stack([right, down, fwd], axis=1))
    return np.array(rots)


def drive(n=120, curve=0.0, seed=1):
    """World camera centres along a road 120 m long, their rotations, and a model frame."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 120, n)
    x = 530000 + s
    y = 180000 + curve * (s / 120) ** 2 * 30
    z = 12 + 0.01 * s
    world = np.stack([x, y, z], 1)
    heading = np.arctan2(np.gradient(y), np.gradient(x))
    rot_w = level_camera_rotations(heading)
    # An arbitrary model frame: world = sim_true(model).
    r_true = _axis_rotation(rng.normal(size=3), 1.1)
    sim_true = Similarity(3.7, r_true, np.array([529990.0, 180020.0, 5.0]))
    model = ((world - sim_true.translation_m) @ r_true) / sim_true.scale
    rot_m = np.einsum("ji,kjl->kil", r_true, rot_w)
    return s, world, rot_w, model, rot_m, sim_true


def fixes_for(world, s, rng, margin_m=25.0, sigma_good=0.03):
    """Good RTK fixes in both margins, bad ones inside, a few confident multipath outliers."""
    in_margin = (s < margin_m) | (s > s[-1] - margin_m)
    fixes = world + rng.normal(scale=sigma_good, size=world.shape)
    status = np.where(in_margin, 2, 0)
    sigma = np.where(in_margin, sigma_good, 6.0)
    fixes[~in_margin] += rng.normal(scale=8.0, size=((~in_margin).sum(), 3))
    outliers = rng.choice(np.flatnonzero(in_margin), 4, replace=False)
    fixes[outliers] += np.array([3.0, -2.0, 1.0])
    return fixes, status, sigma, outliers


def roll_error_deg(rot_est_w, rot_w):
    down_est, down = rot_est_w[:, :, 1].mean(0), rot_w[:, :, 1].mean(0)
    return math.degrees(math.acos(np.clip(down_est @ down / np.linalg.norm(down_est) / np.linalg.norm(down), -1, 1)))


def test_umeyama_recovers_exact_similarity():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(20, 3))
    sim = Similarity(2.5, _axis_rotation(np.array([1.0, 2, 3]), 0.7), np.array([10.0, -4, 2]))
    est = umeyama(src, sim.apply(src))
    assert est.scale == pytest.approx(2.5)
    np.testing.assert_allclose(est.rotation, sim.rotation, atol=1e-9)
    np.testing.assert_allclose(est.translation_m, sim.translation_m, atol=1e-9)


def test_straight_drive_rejects_bad_fixes_and_fixes_roll_with_level_prior():
    s, world, rot_w, model, rot_m, sim_true = drive()
    rng = np.random.default_rng(2)
    fixes, status, sigma, outliers = fixes_for(world, s, rng)
    res = estimate_georef(model, rot_m, fixes, status, sigma, s)
    est_world = res.sim.apply(model)
    err = np.linalg.norm(est_world - world, axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.1  # the whole trajectory, also the canyon part
    assert res.sim.scale == pytest.approx(sim_true.scale, rel=0.01)
    assert not res.inlier[outliers].any()
    assert not res.used[(s > 25) & (s < 95)].any()  # canyon fixes carry no weight
    assert res.roll_prior_applied
    rot_est_w = np.einsum("ij,kjl->kil", res.sim.rotation, rot_m)
    assert roll_error_deg(rot_est_w, rot_w) < 1.0
    # A point 5 m beside and 3 m above the road lands where it belongs only with roll right.
    p_world = world[60] + np.array([0.0, 5.0, 3.0])
    p_model = ((p_world - sim_true.translation_m) @ sim_true.rotation) / sim_true.scale
    assert np.linalg.norm(res.sim.apply(p_model) - p_world) < 0.15
    assert res.rmse_m < 0.1


def test_centres_cannot_tell_roll_on_a_straight_drive_but_the_level_prior_can():
    s, world, rot_w, model, rot_m, _sim_true = drive(seed=3)
    rng = np.random.default_rng(4)
    fixes, status, sigma, _ = fixes_for(world, s, rng)
    res = estimate_georef(model, rot_m, fixes, status, sigma, s)
    # Roll the fitted map 150 deg about the trajectory: the centres fit (almost) as well.
    axis = (world[-1] - world[0]) / np.linalg.norm(world[-1] - world[0])
    turn = _axis_rotation(axis, math.radians(150))
    centre = world.mean(0)
    tilted = Similarity(res.sim.scale, turn @ res.sim.rotation, turn @ (res.sim.translation_m - centre) + centre)
    r_fit = np.linalg.norm(res.sim.apply(model) - world, axis=1).mean()
    r_tilt = np.linalg.norm(tilted.apply(model) - world, axis=1).mean()
    assert r_tilt < r_fit + 0.1
    tilted_rot = np.einsum("ij,kjl->kil", tilted.rotation, rot_m)
    assert roll_error_deg(tilted_rot, rot_w) > 100
    fitted_rot = np.einsum("ij,kjl->kil", res.sim.rotation, rot_m)
    assert roll_error_deg(fitted_rot, rot_w) < 1.0


def test_curved_drive_needs_no_prior():
    # Good fixes along a curve: the centres alone fix the roll.
    s, world, _rot_w, model, rot_m, _ = drive(curve=3.0, seed=5)
    rng = np.random.default_rng(6)
    fixes, status, sigma, _ = fixes_for(world, s, rng, margin_m=61.0)
    res = estimate_georef(model, rot_m, fixes, status, sigma, s)
    assert not res.roll_prior_applied
    assert np.sqrt(np.mean(np.linalg.norm(res.sim.apply(model) - world, axis=1) ** 2)) < 0.1
    assert res.level_error_deg < 1.0


def test_too_few_good_fixes_is_a_clear_error():
    s, world, _rot_w, model, rot_m, _ = drive(seed=7)
    rng = np.random.default_rng(8)
    fixes, status, sigma, _ = fixes_for(world, s, rng)
    status = np.where(s < 2.5, 2, 0)
    sigma = np.where(s < 2.5, 0.03, 6.0)
    with pytest.raises(GeorefError, match=r"only \d+ good GNSS fixes.*need >= 6"):
        estimate_georef(model, rot_m, fixes, status, sigma, s, what="segment seg-001")


def test_clustered_good_fixes_is_a_clear_error():
    s, world, _rot_w, model, rot_m, _ = drive(seed=9)
    rng = np.random.default_rng(10)
    fixes, status, sigma, _ = fixes_for(world, s, rng)
    near_start = s < 10
    status = np.where(near_start, 2, -1)
    with pytest.raises(GeorefError, match="clustered within"):
        estimate_georef(model, rot_m, fixes, status, sigma, s, what="segment seg-001")


def _l_route():
    """A 300 m street north, a 20 deg bend, 200 m on: the route polyline and its chainage."""
    b = math.radians(20.0)
    pts = np.array([[0.0, 0.0], [0.0, 300.0], [200.0 * math.sin(b), 300.0 + 200.0 * math.cos(b)]])
    return pts, np.array([0.0, 300.0, 500.0])


def _drifted_drive(route_xy, lane_m=-1.6, step_m=0.9):
    """True camera centres along the route (lane offset, on a 10 m high flat ground + 1.6 m) and
    the same trajectory with monocular-SfM-like drift: heading creeping 1.5 deg and scale 1 %
    over the drive, growing faster and faster."""
    seg = np.diff(route_xy, axis=0)
    lens = np.linalg.norm(seg, axis=1)
    s = np.arange(0.0, lens.sum(), step_m)
    i = np.minimum(np.searchsorted(np.cumsum(lens), s, side="right"), len(seg) - 1)
    t0 = s - np.concatenate([[0.0], np.cumsum(lens)])[i]
    u = seg[i] / lens[i][:, None]
    xy = route_xy[i] + u * t0[:, None] + np.stack([u[:, 1], -u[:, 0]], 1) * lane_m
    truth = np.column_stack([xy, np.full(len(s), 11.6)])
    steps = np.diff(truth, axis=0)
    frac = np.linspace(0, 1, len(steps))
    ang = np.radians(1.5) * frac ** 2
    c, sn = np.cos(ang), np.sin(ang)
    rot = np.stack([c * steps[:, 0] - sn * steps[:, 1], sn * steps[:, 0] + c * steps[:, 1]], 1) * (1 + 0.01 * frac ** 2)[:, None]
    drifted = np.vstack([truth[:1], truth[:1] + np.column_stack([np.cumsum(rot, axis=0), np.cumsum(steps[:, 2])])])
    drifted[:, 2] += 0.3 * frac.max() * np.linspace(0, 1, len(s)) ** 2  # and sinking/rising a little
    return truth, drifted


def test_refinement_along_the_route_takes_out_drift_the_similarity_cannot():
    from geoloc_studio.mapping.georef import refine_along_route

    route, chain = _l_route()
    truth, drifted = _drifted_drive(route)
    k = len(truth)
    ends = np.zeros(k, bool)
    ends[:30] = ends[-30:] = True  # RTK only in the first and last ~27 m
    rng = np.random.default_rng(4)
    fixes = np.where(ends[:, None], truth + rng.normal(0, 0.02, (k, 3)), np.nan)
    sig = np.full((k, 3), 0.02)
    sim = umeyama(drifted[ends], fixes[ends])
    world = sim.apply(drifted)
    before = np.linalg.norm(world - truth, axis=1)
    delta, info = refine_along_route(world, fixes, sig, route, chain, lambda x, y: np.full(np.shape(x), 10.0),
                                     GeorefConfig())
    after = np.linalg.norm(world + delta - truth, axis=1)
    assert before.max() > 1.0
    assert after.max() < 0.5 * before.max() and np.sqrt(np.mean(after ** 2)) < 0.35 * np.sqrt(np.mean(before ** 2))
    assert info["lane_offset_m"] == pytest.approx(-1.6, abs=0.1)
    assert info["camera_height_m"] == pytest.approx(1.6, abs=0.05)
    assert info["route_constrained_keyframes"] < k  # the bend itself is left out
    # the lane-keeping term is what removes the cross-track drift: without it much less goes
    d1, _ = refine_along_route(world, fixes, sig, route, chain, None, GeorefConfig(route_lateral_sigma_m=0.0))
    assert np.sqrt(np.mean(np.linalg.norm(world + d1 - truth, axis=1) ** 2)) > 2 * np.sqrt(np.mean(after ** 2))


def _canyon(length_m=420.0, half_width_m=9.0, block_m=50.0, gap_m=10.0, angle_deg=31.0):
    """A straight street (along +y before turning by ``angle_deg``) lined on both sides by 40 m
    deep blocks of varied height, broken by side streets: (dsm, dtm, polygons with heights,
    the route polyline, its chainage, rotation)."""
    from rasterio.features import rasterize
    from rasterio.transform import from_origin
    from shapely import affinity
    from shapely.geometry import box

    from geoloc_studio.terrain.dsm import DsmWindow

    rng = np.random.default_rng(3)
    x0, y0, size = 530000.0, 181000.0, 700
    c = np.array([x0 + size / 2, y0 + size / 2])
    a = math.radians(angle_deg)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    polys = []
    for side in (-1, 1):
        y = -length_m / 2 - 40
        while y < length_m / 2 + 40:
            x_in, x_out = (half_width_m, half_width_m + 40) if side > 0 else (-half_width_m - 40, -half_width_m)
            b = box(x_in, y, x_out, y + block_m * rng.uniform(0.6, 1.2))
            polys.append((affinity.translate(affinity.rotate(b, angle_deg, origin=(0, 0)), *c), 10.0 + rng.uniform(8, 30)))
            y = b.bounds[3] + gap_m
    tr = from_origin(x0, y0 + size, 1.0, 1.0)
    roofs = rasterize(((p, h) for p, h in polys), out_shape=(size, size), transform=tr, fill=np.nan, dtype="float32")
    z = np.where(np.isnan(roofs), 10.0, roofs).astype(np.float32)
    from pyproj import CRS

    crs = CRS.from_epsg(27700)
    route = (np.array([[0.0, -length_m / 2 - 30], [0.0, length_m / 2 + 30]]) @ rot.T) + c
    return DsmWindow(z, tr, crs), DsmWindow(np.full_like(z, 10.0), tr, crs), polys, route, rot


def _facade_points(polys, traj, rng, per_keyframe=12, max_range_m=25.0):
    """Points on the walls a camera on ``traj`` sees: (points, index of the keyframe each belongs to)."""
    pts, owner = [], []
    for j in range(0, len(traj), 2):
        for poly, roof in polys:
            ring = np.asarray(poly.exterior.coords)
            for a, b in itertools.pairwise(ring):
                t = rng.uniform(0, 1, per_keyframe)
                p = a + (b - a) * t[:, None]
                near = np.linalg.norm(p - traj[j, :2], axis=1) < max_range_m
                if not near.any():
                    continue
                z = rng.uniform(12.5, roof, near.sum())
                pts.append(np.column_stack([p[near], z]))
                owner.append(np.full(near.sum(), j))
    return np.vstack(pts), np.concatenate(owner)


def test_facades_against_the_dsm_walls_take_out_the_along_track_drift():
    """Monocular drift along a straight canyon cannot be seen by the lane or the ground; the side
    streets and steps in the roof line of the DSM's walls see it."""
    from scipy.spatial import cKDTree

    from geoloc_studio.mapping.georef import WallTerm, moved_points, refine_along_route
    from geoloc_studio.terrain.walls import wall_field

    dsm, dtm, polys, route, _rot = _canyon()
    chain = np.array([0.0, np.linalg.norm(route[1] - route[0])])
    truth, _ = _drifted_drive(route, lane_m=-1.6, step_m=0.9)
    # scale drifting +-2 % and back (the sample's canyons: ~1 m along-track in the middle)
    steps = np.diff(truth, axis=0)
    scale = 1 + 0.02 * np.sin(2 * np.pi * np.linspace(0, 1, len(truth)))
    drifted = np.vstack([truth[:1], truth[:1] + np.cumsum(steps * scale[1:, None], 0)])
    rng = np.random.default_rng(5)
    pts_true, owner = _facade_points(polys, truth, rng)
    # a drift of scale: the model around each keyframe is that much too big, the street too
    pts_drift = drifted[owner] + (pts_true - truth[owner]) * scale[owner, None]
    k = len(truth)
    ends = np.zeros(k, bool)
    ends[:25] = ends[-25:] = True
    fixes = np.where(ends[:, None], truth + rng.normal(0, 0.02, (k, 3)), np.nan)
    sig = np.full((k, 3), 0.02)
    # the drift starts at the first keyframe, so the drifted model is already in the world frame
    # (a similarity fitted to the collinear fixes alone could leave the roll about the street)
    world, pts_w = drifted, pts_drift
    _, near = cKDTree(world).query(pts_w)
    field = wall_field(dsm, dtm)
    term = WallTerm(field, pts_w, near, field.level_index(pts_w[:, 2] - 10.0))
    ground = lambda x, y: np.full(np.shape(x), 10.0)
    d0, _ = refine_along_route(world, fixes, sig, route, chain, ground, GeorefConfig())
    d1, info = refine_along_route(world, fixes, sig, route, chain, ground, GeorefConfig(), walls=term)
    u = (route[1] - route[0]) / np.linalg.norm(route[1] - route[0])
    along0 = (world + d0 - truth)[:, :2] @ u
    along1 = (world + d1 - truth)[:, :2] @ u
    assert np.sqrt(np.mean(along0 ** 2)) > 0.5  # the drift the lane and the ground leave
    assert np.sqrt(np.mean(along1 ** 2)) < 0.2 * np.sqrt(np.mean(along0 ** 2))
    assert np.sqrt(np.mean(along1 ** 2)) < 0.1
    assert info["wall_windows_along"] >= 8 and info["wall_windows_across"] > info["wall_windows_along"]
    # the points come back too, the street's width with them (they follow the local stretch)
    pts_back = moved_points(pts_w, near, world, world + d1)
    assert np.sqrt(np.mean(np.sum((pts_back - pts_true) ** 2, axis=1))) < 0.15
