"""Hostile map-pack manifests: files outside the pack, wrong types, absent keys; never read, never a traceback."""

from __future__ import annotations

import copy
import hashlib
import json

import pytest
from hostile_kit import case, cases

CODEC = b"codec bytes"


def good_manifest() -> dict:
    sha = hashlib.sha256(CODEC).hexdigest()
    return {
        "format": "geoloc-studio-map-pack", "schema_version": 1, "segment": {"id": "seg-001"}, "crs": "EPSG:27700",
        "origin_m": [530000.0, 181000.0, 10.0],
        "camera": {"model": "PINHOLE", "width_px": 640, "height_px": 480, "fx_px": 500.0, "fy_px": 500.0,
                   "cx_px": 320.0, "cy_px": 240.0},
        "descriptor": {"type": "sift-pca-uint8", "dims": 32, "codec": "descriptor_codec.npz"},
        "tiles": {"resolution_m": 20.0, "metadata": "pointcloud_map_metadata.yaml",
                  "index": [{"name": "t0", "pcd": "t0.pcd", "descriptors": "t0.desc.npy", "x_min_m": 0.0,
                             "y_min_m": 0.0, "points": 1}]},
        "files": {"descriptor_codec.npz": {"sha256": sha, "bytes": len(CODEC)},
                  "t0.pcd": {"sha256": sha, "bytes": len(CODEC)}, "t0.desc.npy": {"sha256": sha, "bytes": len(CODEC)}},
    }


def _set(doc: dict, dotted: str, value) -> dict:
    doc = copy.deepcopy(doc)
    node = doc
    *head, last = dotted.split("/")
    for k in head:
        node = node[int(k)] if k.isdigit() else node[k]
    if value is KeyError:
        del node[last]
    elif last.isdigit():
        node[int(last)] = value
    else:
        node[last] = value
    return doc


MUTATIONS = [
    ("files", {"../../../etc/hostname": {"sha256": "0" * 64, "bytes": 1}}, "leaves the map pack folder"),
    ("files", {"/etc/hostname": {"sha256": "0" * 64, "bytes": 1}}, "leaves the map pack folder"),
    ("descriptor/codec", "../outside.npz", "'files' does not list"),
    ("files", [1, 2], "manifest key 'files'"),
    ("files/t0.pcd", "abc", "files.t0.pcd"),
    ("files/t0.pcd", {"sha256": 5, "bytes": "x"}, "files.t0.pcd"),
    ("origin_m", "530000,181000", "origin_m"),
    ("origin_m", [1.0, float("nan"), 2.0], "origin_m"),
    ("crs", 27700, "crs"),
    ("descriptor", {"dims": "32", "codec": "descriptor_codec.npz"}, "descriptor"),
    ("descriptor/dims", 100000, "descriptor"),
    ("camera", {"fx_px": 0}, "camera"),
    ("camera/fx_px", -5.0, "camera"),
    ("tiles", [], "tiles"),
    ("tiles/resolution_m", 0, "tiles"),
    ("tiles/index/0/pcd", ["t0.pcd"], "tiles.index[0]"),
    ("tiles/index/0/pcd", "../../etc/hostname", "tiles.index[0]"),
    ("tiles/index/0/x_min_m", "left", "tiles.index[0]"),
    ("schema_version", "1", "schema_version"),
    ("format", "something-else", "not a geoloc-studio map pack"),
    ("segment", KeyError, "lacks 'segment'"),
]


@pytest.mark.parametrize(("key", "value", "words"), cases("map packs", MUTATIONS))
def test_bad_manifest_is_refused_before_anything_is_read(tmp_path, key, value, words):
    from geoloc_studio.mapping.mappack import MapPack, MapPackError

    pack = tmp_path / "maps" / "seg-001"
    pack.mkdir(parents=True)
    for name in ("descriptor_codec.npz", "t0.pcd", "t0.desc.npy"):
        (pack / name).write_bytes(CODEC)
    (pack / "manifest.json").write_text(json.dumps(_set(good_manifest(), key, value)))
    with pytest.raises(MapPackError) as exc:
        MapPack.open(pack)
    assert "manifest.json" in str(exc.value) and words in str(exc.value), str(exc.value)


@pytest.mark.parametrize("text", cases("map packs", ["", "{", "[]", "null", '"x"', "\x00\x01"]))
def test_manifest_that_is_not_a_json_object(tmp_path, text):
    from geoloc_studio.mapping.mappack import MapPack, MapPackError

    pack = tmp_path / "p"
    pack.mkdir()
    (pack / "manifest.json").write_text(text)
    with pytest.raises(MapPackError, match=r"manifest\.json"):
        MapPack.open(pack)


@case("map packs")
def test_member_symlinked_out_of_the_pack_is_not_read(tmp_path):
    from geoloc_studio.mapping.mappack import MapPack, MapPackError

    pack = tmp_path / "p"
    pack.mkdir()
    (tmp_path / "secret").write_bytes(CODEC)
    (pack / "descriptor_codec.npz").symlink_to(tmp_path / "secret")
    for name in ("t0.pcd", "t0.desc.npy"):
        (pack / name).write_bytes(CODEC)
    (pack / "manifest.json").write_text(json.dumps(good_manifest()))
    with pytest.raises(MapPackError, match=r"leads outside the map pack"):
        MapPack.open(pack)
