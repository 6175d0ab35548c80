"""The viewer's scene, built from generated projects in two CRSs (no browser, no viser)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from geoloc_studio.forecast.segments import MODE_GNSS, MODE_VISUAL
from geoloc_studio.project import Project
from geoloc_studio.viewer.lod import allocate, chunks, lod_order
from geoloc_studio.viewer.scene import build_scene
from viewer_fixtures import ORIGINS, SEGMENTS, facade_points, write_project

CRSS = ["EPSG:27700", "EPSG:32756"]


@pytest.fixture(scope="module", params=CRSS)
def project(request, tmp_path_factory):
    root = write_project(tmp_path_factory.mktemp(request.param.replace(":", "")), request.param)
    return Project.load(root)


def test_points_are_float32_relative_to_a_local_origin_and_exact(project):
    scene = build_scene(project)
    assert scene.warnings == []
    assert scene.notes == ["seg-b: no map pack yet (build it with `geoloc-studio build-map --segment seg-b`)"]
    assert [p.segment_id for p in scene.packs] == ["seg-a"]
    # whole metres, near the shown segments (not at the CRS's false origin)
    assert np.all(scene.origin_m == np.floor(scene.origin_m))
    x0, y0 = ORIGINS[project.model.crs]
    assert abs(scene.origin_m[0] - x0) < 500 and abs(scene.origin_m[1] - y0) < 500
    pts = np.concatenate([t.points for t in scene.tiles])
    assert pts.dtype == np.float32 and len(pts) == scene.point_count == 20000
    assert np.abs(pts).max() < 600  # small numbers: float32 keeps ~0.05 mm steps at this size
    # every point comes back to its absolute position within a millimetre, in any order
    truth, rgb = facade_points(project.model.crs, (SEGMENTS[0]["start_m"], SEGMENTS[0]["end_m"]), 20000)
    back = np.sort(pts.astype(np.float64) + scene.origin_m, axis=0)
    assert np.abs(back - np.sort(truth, axis=0)).max() < 1e-3
    colours = np.concatenate([t.rgb for t in scene.tiles])
    assert colours.dtype == np.uint8 and sorted(map(tuple, colours)) == sorted(map(tuple, rgb))
    obs = np.concatenate([t.observations for t in scene.tiles])
    assert obs.min() >= 3 and obs.max() < 40


def test_keyframes_qa_and_route(project):
    scene = build_scene(project)
    kf = scene.packs[0].keyframes
    assert len(kf.names) == 50 and kf.positions.dtype == np.float32
    # camera centres 1.8 m right of the centreline at 1.6 m above the ground, looking along +x
    abs_c = kf.positions.astype(np.float64) + scene.origin_m
    assert np.allclose(abs_c[:, 1], ORIGINS[project.model.crs][1] - 1.8, atol=1e-3)
    assert np.allclose(np.abs(kf.wxyz), 0.5)  # the level +x-facing camera's quaternion
    assert kf.fov_rad == pytest.approx(2 * np.arctan(240 / 500)) and kf.aspect == pytest.approx(4 / 3)

    (qa,) = scene.qa
    assert (qa.segment_id, qa.drive, qa.stale) == ("seg-a", "qa", False)
    assert qa.success.sum() == qa.summary["succeeded"] and (~qa.success).sum() > 0
    # failed frames are placed where the reference says they were expected
    failed = ~qa.success
    assert np.isfinite(qa.positions[failed]).all()
    assert np.allclose(qa.positions[failed], qa.reference[failed])
    assert np.nanmax(qa.error_m) < 0.1 and np.isnan(qa.error_m[failed]).all()

    r = scene.route
    assert r.points.dtype == np.float32
    # the route stands on the DTM (12 m) plus its lift, in scene coordinates
    assert np.allclose(r.points[:, 2].astype(np.float64) + scene.origin_m[2], 12.3, atol=1e-3)
    seg_a = (r.chainage_m >= 60) & (r.chainage_m <= 160)
    assert (r.mode[seg_a] == MODE_VISUAL).all()
    assert [s["id"] for s in r.segments] == ["seg-a", "seg-b"]
    assert set(scene.focus) == {"seg-a", "seg-b"}


def test_route_modes_come_from_the_forecast(project):
    from geoloc_studio.forecast.pipeline import run_forecast

    forecast = run_forecast(project)
    scene = build_scene(project, forecast=forecast)
    outside = (scene.route.chainage_m < 60) | ((scene.route.chainage_m > 160) & (scene.route.chainage_m < 360))
    assert (scene.route.mode[outside & ~forecast.unknown] == MODE_GNSS).all()


def test_segment_choice_and_unknown_segment(project):
    scene = build_scene(project, ["seg-b"])
    assert scene.packs == [] and scene.segment_ids == ["seg-b"] and scene.route is not None
    from geoloc_studio.errors import InputError

    with pytest.raises(InputError, match="no segment 'seg-z'"):
        build_scene(project, ["seg-z"])


def test_lod_budget_prefers_near_tiles_and_keeps_messages_small():
    counts = np.array([100_000, 100_000, 100_000, 100_000])
    dist = np.array([10.0, 100.0, 400.0, 50.0])
    take = allocate(counts, dist, 100_000)
    assert take.sum() == 100_000 and (take <= counts).all() and (take > 0).all()
    assert take[0] == take[3] > take[1] > take[2]  # within 60 m: full share; then falling with distance
    assert (allocate(counts, dist, 10**9) == counts).all()
    order = lod_order(1000, "seg/0_0")
    assert sorted(order) == list(range(1000)) and (lod_order(1000, "seg/0_0") == order).all()
    sl = chunks(1_200_001)
    assert sum(s.stop - s.start for s in sl) == 1_200_001
    assert max(s.stop - s.start for s in sl) * 15 < 10e6  # bytes per message, far from viser's 50 MB


def test_corrupt_and_foreign_packs_are_skipped_with_named_warnings(tmp_path):
    root = write_project(tmp_path / "p", with_qa=False)
    tiles = sorted((root / "maps" / "seg-a" / "tiles").glob("*.pcd"))
    bad_tile = tiles[0]
    bad_tile.write_bytes(bad_tile.read_bytes()[:-40])
    warned = []
    scene = build_scene(Project.load(root), warn=warned.append)
    assert warned == scene.warnings and len(warned) == 1
    assert str(bad_tile) in warned[0] and "checksum mismatch" in warned[0]
    assert len(scene.packs[0].tiles) == len(tiles) - 1 and scene.point_count > 0

    manifest = root / "maps" / "seg-a" / "manifest.json"
    manifest.write_text("{not json")
    scene = build_scene(Project.load(root))
    assert scene.packs == [] and scene.route is not None
    assert any(str(manifest) in w and "unreadable" in w for w in scene.warnings)

    from viewer_fixtures import SEGMENTS, write_pack

    # The pack writer never replaces a folder that is not a valid pack (issue 12): clear it first.
    shutil.rmtree(root / "maps" / "seg-a")
    write_pack(root / "maps" / "seg-a", "EPSG:32756", SEGMENTS[0], 500)
    scene = build_scene(Project.load(root))
    assert scene.packs == [] and "is in EPSG:32756, the project in EPSG:27700" in scene.warnings[0]


def test_a_broken_saved_run_is_skipped(tmp_path):
    root = write_project(tmp_path / "p")
    run = root / "qa" / "relocalise" / "seg-a--qa.json"
    run.write_text(json.dumps({"frames": "nope"}))
    scene = build_scene(Project.load(root))
    assert scene.qa == [] and len(scene.packs) == 1
    assert any(str(run) in w for w in scene.warnings)
