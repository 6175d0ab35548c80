"""Map pack format: write, open with checksum verification, tiles, corrupt packs rejected."""

from __future__ import annotations

import json

import numpy as np
import pytest

from geoloc_studio.mapping.frames import Camera
from geoloc_studio.mapping.mappack import (
    DescriptorCodec,
    MapContent,
    MapPack,
    MapPackError,
    read_tile_metadata,
    write_map_pack,
)


def sift_like(n: int, rng) -> np.ndarray:
    """Unit-norm non-negative 128-vectors in COLMAP's uint8 scale, with structure to learn."""
    basis = np.abs(rng.normal(size=(16, 128)))
    x = np.abs(rng.normal(size=(n, 16))) @ basis + 0.05 * np.abs(rng.normal(size=(n, 128)))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return np.clip(np.rint(x * 512), 0, 255).astype(np.uint8)


def content(n=3000, dims=32, seed=0) -> tuple[MapContent, np.ndarray]:
    rng = np.random.default_rng(seed)
    pts = np.column_stack([530100 + rng.uniform(0, 80, n), 180200 + rng.uniform(-8, 8, n), 10 + rng.uniform(0, 12, n)])
    sift = sift_like(n, rng)
    codec = DescriptorCodec.fit(sift, dims)
    k = 40
    c = MapContent(
        segment={"id": "seg-001", "start_m": 100.0, "end_m": 160.0, "margin_m": 10.0},
        crs="EPSG:27700",
        points_m=pts,
        colors=rng.integers(0, 256, (n, 3), dtype=np.uint8),
        observations=rng.integers(2, 30, n),
        descriptors=codec.encode(sift),
        codec=codec,
        keyframe_names=[f"{i:05d}.jpg" for i in range(k)],
        keyframe_stamps_s=np.linspace(0, 20, k),
        keyframe_chainage_m=np.linspace(90, 170, k),
        keyframe_centres_m=np.column_stack([np.linspace(530100, 530180, k), np.full(k, 180200.0), np.full(k, 11.5)]),
        keyframe_quat_xyzw=np.tile([0.5, -0.5, 0.5, -0.5], (k, 1)),
        camera=Camera(640, 480, 500.0, 500.0, 320.0, 240.0),
        source_drive={"name": "mapping", "path": "drives/mapping.mcap", "sha256": "ab" * 32},
        build_settings={"spacing_m": 0.75},
        georef={"rmse_m": 0.05},
    )
    return c, sift


def test_write_open_roundtrip(tmp_path):
    c, _ = content()
    manifest = write_map_pack(c, tmp_path / "maps" / "seg-001")
    pack = MapPack.open(tmp_path / "maps" / "seg-001")
    assert pack.manifest["schema_version"] == 1
    assert pack.manifest["counts"] == {"points": 3000, "keyframes": 40, "tiles": manifest["counts"]["tiles"]}
    assert manifest["counts"]["tiles"] >= 5  # 80 m x 16 m on a 20 m grid
    assert pack.manifest["crs"] == "EPSG:27700"
    assert pack.manifest["source_drive"]["sha256"] == "ab" * 32
    assert pack.manifest["bytes"]["total"] == sum(f["bytes"] for k, f in manifest["files"].items())
    allpts = pack.load()
    assert len(allpts.points_m) == 3000
    # float32 relative to the origin keeps millimetres at British National Grid magnitudes.
    order_in = np.lexsort(c.points_m.T)
    order_out = np.lexsort(allpts.points_m.T)
    np.testing.assert_allclose(allpts.points_m[order_out], c.points_m[order_in], atol=2e-3)
    np.testing.assert_array_equal(allpts.descriptors[order_out], c.descriptors[order_in])
    np.testing.assert_array_equal(allpts.colors[order_out], c.colors[order_in])
    kf = pack.keyframes()
    assert kf["names"][3] == "00003.jpg"
    np.testing.assert_allclose(kf["centres_m"], c.keyframe_centres_m, atol=1e-3)
    assert pack.camera == c.camera


def test_tiles_near_a_position_load_only_local_points(tmp_path):
    c, _ = content()
    write_map_pack(c, tmp_path / "p")
    pack = MapPack.open(tmp_path / "p")
    near = pack.tiles_near(np.array([530110.0, 180200.0]), 15.0)
    assert 0 < len(near) < len(pack.tiles)
    local = pack.load(near)
    assert local.points_m[:, 0].max() < 530110 + 15 + pack.tile_size_m
    x_res, y_res, tiles = read_tile_metadata(tmp_path / "p" / "pointcloud_map_metadata.yaml")
    assert x_res == y_res == 20.0
    assert set(tiles) == {f"{t['name']}.pcd" for t in pack.tiles}
    # Every point of a tile lies inside the square the Autoware index gives it.
    for t in pack.tiles:
        xy = pack.tile(t["name"]).points_m[:, :2] - pack.origin_m[:2]
        x0, y0 = tiles[f"{t['name']}.pcd"]
        assert np.all((xy[:, 0] >= x0) & (xy[:, 0] <= x0 + 20) & (xy[:, 1] >= y0) & (xy[:, 1] <= y0 + 20))


def test_tiles_are_pcd_that_open3d_reads(tmp_path):
    import open3d as o3d

    c, _ = content(n=500)
    write_map_pack(c, tmp_path / "p")
    pack = MapPack.open(tmp_path / "p")
    t = pack.tiles[0]
    pcd = o3d.io.read_point_cloud(str(tmp_path / "p" / t["pcd"]))
    assert len(pcd.points) == t["points"]
    np.testing.assert_allclose(np.asarray(pcd.points) + pack.origin_m, pack.tile(t["name"]).points_m, atol=1e-3)


def test_codec_keeps_nearest_neighbours():
    rng = np.random.default_rng(3)
    sift = sift_like(4000, rng)
    codec = DescriptorCodec.fit(sift[:3000], 32)
    db, q = sift[:3000], sift[3000:3200]
    # Queries: noisy copies of database descriptors.
    truth = rng.integers(0, 3000, len(q))
    noisy = np.clip(db[truth].astype(float) + rng.normal(scale=6, size=(len(q), 128)), 0, 255)
    codes = codec.decode(codec.encode(db))
    proj = codec.project(noisy)
    nn = np.argmin(((proj[:, None, :] - codes[None]) ** 2).sum(2), axis=1)
    assert np.mean(nn == truth) > 0.9
    assert codec.encode(db).nbytes == 3000 * 32  # 4x smaller than raw SIFT


def test_corrupted_pack_is_rejected_naming_the_file(tmp_path):
    c, _ = content(n=800)
    write_map_pack(c, tmp_path / "p")
    tile = MapPack.open(tmp_path / "p").tiles[0]["pcd"]
    path = tmp_path / "p" / tile
    data = bytearray(path.read_bytes())
    data[-5] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(MapPackError, match=rf"{tile}: checksum mismatch"):
        MapPack.open(tmp_path / "p")


def test_missing_file_and_bad_manifest_are_rejected(tmp_path):
    c, _ = content(n=800)
    write_map_pack(c, tmp_path / "p")
    (tmp_path / "p" / "keyframes.csv").unlink()
    with pytest.raises(MapPackError, match=r"keyframes\.csv: map pack file missing"):
        MapPack.open(tmp_path / "p")
    write_map_pack(c, tmp_path / "q")
    m = json.loads((tmp_path / "q" / "manifest.json").read_text())
    m["schema_version"] = 99
    (tmp_path / "q" / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(MapPackError, match="schema_version 99 is not supported"):
        MapPack.open(tmp_path / "q")
    (tmp_path / "q" / "manifest.json").write_text("{not json")
    with pytest.raises(MapPackError, match="manifest unreadable"):
        MapPack.open(tmp_path / "q")
    with pytest.raises(MapPackError, match="manifest missing"):
        MapPack.open(tmp_path / "nowhere")


def test_rewrite_replaces_the_pack(tmp_path):
    c, _ = content(n=800)
    write_map_pack(c, tmp_path / "p")
    c2, _ = content(n=300, seed=1)
    write_map_pack(c2, tmp_path / "p")
    assert MapPack.open(tmp_path / "p").manifest["counts"]["points"] == 300
    assert [p.name for p in tmp_path.iterdir()] == ["p"]
