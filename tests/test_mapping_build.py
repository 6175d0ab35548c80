"""A real map build on a small rendered street: interrupted, resumed, georeferenced, packed,
and relocalised with a second drive (pycolmap + open3d, ~1 min on 2 cores)."""

from __future__ import annotations

import json
import shutil
import sqlite3
import threading
import warnings
from contextlib import closing

import numpy as np
import pytest

from geoloc_studio.errors import CancelledError
from geoloc_studio.mapping.build import BuildConfig, BuildInputs, build_map
from geoloc_studio.mapping.georef import GeorefError, run_georef
from geoloc_studio.mapping.keyframes import KeyframeConfig
from geoloc_studio.mapping.mappack import MapPack, MapPackError
from geoloc_studio.mapping.relocalise import reference_positions, relocalise_frames
from geoloc_studio.mapping.stages import read_marker
from mapping_fixtures import CAMERA, Street, make_drive

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def street():
    return Street(length_m=60)


@pytest.fixture(scope="module")
def built(tmp_path_factory, street):
    """Build seg-t (chainage 40-60 m, 10 m margins): cancel during matching, then resume."""
    root = tmp_path_factory.mktemp("build")
    frames, fixes, truth, route_xy, route_chain = make_drive(street, 0, 42, 0.5, good_until_m=8, good_from_m=34)
    loads = []

    def load_drive():
        loads.append(1)
        return frames, fixes, CAMERA

    inputs = BuildInputs("seg-t", 40.0, 60.0, 10.0, "EPSG:27700", route_xy, route_chain,
                         {"name": "mapping", "path": "drives/mapping.mcap", "sha256": "0" * 64}, load_drive)
    config = BuildConfig(keyframes=KeyframeConfig(spacing_m=1.0))
    cancel = threading.Event()

    def progress(frac, msg):
        if "matching" in msg:
            cancel.set()

    with pytest.raises(CancelledError, match="cancelled"):
        build_map(inputs, root / "ws", root / "pack", config, progress=progress, cancel=cancel)
    interrupted = {s: read_marker(root / "ws", s) is not None for s in ("keyframes", "sfm_extract", "sfm_match", "sfm")}
    log = []
    result = build_map(inputs, root / "ws", root / "pack", config, log=log.append)
    return {"root": root, "inputs": inputs, "result": result, "truth": truth, "interrupted": interrupted,
            "loads": len(loads), "log": log}


def test_interrupted_build_resumes_at_the_unfinished_stage(built):
    assert built["interrupted"] == {"keyframes": True, "sfm_extract": True, "sfm_match": False, "sfm": False}
    assert built["result"].skipped == ["keyframes"]
    assert built["loads"] == 1  # the drive was not decoded again
    assert any(line.startswith("keyframes: already done") for line in built["log"])
    # A further rerun does nothing at all.
    again = build_map(built["inputs"], built["root"] / "ws", built["root"] / "pack",
                      BuildConfig(keyframes=KeyframeConfig(spacing_m=1.0)))
    assert again.skipped == ["keyframes", "sfm", "georef", "cleanup", "mappack"]
    # the same build into another pack folder writes that pack (the first is not "it")
    other = build_map(built["inputs"], built["root"] / "ws", built["root"] / "pack2",
                      BuildConfig(keyframes=KeyframeConfig(spacing_m=1.0)))
    assert other.skipped == ["keyframes", "sfm", "georef", "cleanup"]
    assert MapPack.open(built["root"] / "pack2").manifest["counts"] == MapPack.open(built["root"] / "pack").manifest["counts"]


def test_build_registers_and_georeferences(built):
    res = built["result"]
    sfm = res.info["sfm"]
    assert sfm["registered"] == sfm["keyframes"] >= 25
    geo = res.info["georef"]
    assert geo["rmse_m"] < 0.1 and geo["roll_prior_applied"]
    pack = MapPack.open(built["root"] / "pack")
    kf = pack.keyframes()
    ref = reference_positions(kf["stamps_s"], built["truth"])
    err = np.linalg.norm(kf["centres_m"] - ref, axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.15  # including the keyframes inside the "canyon"
    m = pack.manifest
    assert m["segment"]["id"] == "seg-t" and m["crs"] == "EPSG:27700"
    assert m["counts"]["points"] > 500  # the budget: 1200 per 100 m of route
    assert m["bytes_per_100m"] < 500_000
    assert m["build_settings"]["keyframes"]["spacing_m"] == 1.0


def test_held_out_frames_relocalise_within_bounds(built, street):
    qa_frames, qa_fixes, qa_truth, _, _ = make_drive(street, 1.3, 40, 2.5, lateral_m=-0.6, seed=5)
    pack = MapPack.open(built["root"] / "pack")
    results, summary = relocalise_frames(pack, qa_frames, qa_fixes, qa_truth)
    assert summary.frames == len(qa_frames) and summary.with_reference == len(qa_frames)
    assert summary.success_rate >= 0.9
    assert summary.median_error_m < 0.1
    assert summary.p95_error_m < 0.3
    assert all(r.inliers >= 25 for r in results if r.success)


def test_too_few_good_fixes_fail_georeferencing_clearly(built, tmp_path):
    ws = tmp_path / "ws"
    shutil.copytree(built["root"] / "ws", ws)
    doc = json.loads((ws / "keyframes.json").read_text())
    for i, k in enumerate(doc["keyframes"]):
        if k["fix"] is not None and i >= 3:
            k["fix"]["status"] = -1
    (ws / "keyframes.json").write_text(json.dumps(doc))
    with pytest.raises(GeorefError, match=r"segment seg-t: only 3 good GNSS fixes among \d+ keyframes; need >= 6"):
        run_georef(ws, "k", what="segment seg-t")


def test_corrupted_real_pack_is_rejected(built, tmp_path):
    pack_dir = tmp_path / "pack"
    shutil.copytree(built["root"] / "pack", pack_dir)
    desc = pack_dir / MapPack.open(pack_dir).tiles[0]["descriptors"]
    data = bytearray(desc.read_bytes())
    data[len(data) // 2] ^= 0x01
    desc.write_bytes(bytes(data))
    with pytest.raises(MapPackError, match="checksum mismatch"):
        MapPack.open(pack_dir)


def _sift_rows(db_path):
    with closing(sqlite3.connect(db_path)) as db:
        return {table: db.execute(f"SELECT i.name, t.data FROM {table} t JOIN images i USING (image_id) "
                                  "ORDER BY i.name").fetchall() for table in ("keypoints", "descriptors")}


def test_the_same_inputs_give_the_same_pack(built):
    """A second build from scratch (its own workspace: every stage reruns) extracts byte-identical
    SIFT and, nearly always, writes a byte-identical pack. COLMAP's CPU matcher searches an
    approximate (faiss IVF) index; one CI run in about six matched 12 of 375 pairs differently
    (docs/mapping.md, Determinism), so a pack that differs must stay within the documented
    tolerance: keyframe centres 10 mm, orientations 0.02 deg, point count 2 %, fit RMSE 5 mm."""
    root = built["root"]
    again = build_map(built["inputs"], root / "ws-again", root / "pack-again", BuildConfig(keyframes=KeyframeConfig(spacing_m=1.0)))
    assert again.skipped == []
    assert _sift_rows(root / "ws-again/sfm/database.db") == _sift_rows(root / "ws/sfm/database.db")
    a, b = MapPack.open(root / "pack"), MapPack.open(root / "pack-again")
    first, second = a.manifest, b.manifest
    files = sorted(k for k in first["files"].keys() | second["files"].keys()
                   if first["files"].get(k) != second["files"].get(k))
    if not files:
        assert first["georef"] == second["georef"]
        return
    ka, kb = a.keyframes(), b.keyframes()
    assert ka["names"] == kb["names"], f"pack files differ: {files}; keyframes differ"
    centre_mm = 1000 * np.abs(ka["centres_m"] - kb["centres_m"]).max()
    dot = np.abs(np.sum(ka["quat_xyzw"] * kb["quat_xyzw"], axis=1)).clip(max=1.0)
    turn_deg = np.degrees(2 * np.arccos(dot)).max()
    points = first["counts"]["points"], second["counts"]["points"]
    rmse_mm = 1000 * abs(first["georef"]["rmse_m"] - second["georef"]["rmse_m"])
    what = (f"pack files differ: {files}; keyframe centres by {centre_mm:.2f} mm, orientations by "
            f"{turn_deg:.4f} deg, points {points}, fit RMSE by {rmse_mm:.2f} mm")
    warnings.warn(f"not byte-identical (within tolerance?): {what}", stacklevel=1)
    assert centre_mm <= 10 and turn_deg <= 0.02 and abs(points[0] - points[1]) <= 0.02 * max(points) \
        and rmse_mm <= 5, what


def test_uncertainty_per_keyframe_and_tile_says_what_rests_on_sfm(built):
    pack = MapPack.open(built["root"] / "pack")
    kf = pack.keyframes()
    sig = kf["sigma_m"]
    assert np.isfinite(sig).all() and (sig > 0).all()
    u = pack.manifest["georef"]["uncertainty"]
    assert u["method"] == "similarity fit to the GNSS fixes"  # 42 m: too short for the refinement
    # the keyframes' true error lies within 3 sigma along and across the drive for nearly all
    ref = reference_positions(kf["stamps_s"], built["truth"])
    err = kf["centres_m"] - ref
    along = np.abs(err[:, 0])  # the street runs along x
    across = np.abs(err[:, 1])
    assert np.mean(along <= 3 * sig[:, 0]) >= 0.9 and np.mean(across <= 3 * sig[:, 1]) >= 0.9
    # RTK before 8 m and after 34 m of the street: the keyframes between rest on SfM along the street
    inside = (kf["chainage_m"] > 30 + 8 + 10.5) & (kf["chainage_m"] < 30 + 34 - 10.5)
    assert kf["along_sfm_only"][inside].all() and not kf["along_sfm_only"][kf["chainage_m"] < 30 + 8].any()
    assert u["along_sfm_only_m"] and all(a < b for a, b in u["along_sfm_only_m"])
    # sigma grows away from the fixes: largest in the middle
    assert sig[inside, 0].max() > sig[kf["chainage_m"] < 30 + 8, 0].max()
    for t in pack.tiles:
        assert t["sigma_along_m"] > 0 and t["sigma_across_m"] > 0 and isinstance(t["along_sfm_only"], bool)


def test_pack_folders_follow_the_umask(built):
    import os
    import stat

    mode = stat.S_IMODE(os.stat(built["root"] / "pack").st_mode)
    umask = os.umask(0o022)
    os.umask(umask)
    assert mode == 0o777 & ~umask  # was 0700 (mkdtemp)
