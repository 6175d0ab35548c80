"""The whole chain on the mapping tests' street: a pack built by `geoloc-studio build-map` (pycolmap)
from a real MCAP drive, then exported to an Autoware folder and a bundle that round-trips."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from rasterio.transform import from_origin

from export_fixtures import SETS
from geoloc_studio.cli.main import main
from geoloc_studio.mapping.mappack import MapPack, read_tile_metadata
from geoloc_studio.project import Project
from mapping_fixtures import ORIGIN_M, Street, write_project
from terrain_fixtures import write_tif

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not SETS, reason="shared element sets not present")]


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    root = tmp_path_factory.mktemp("street") / "proj"
    write_project(root, Street(length_m=60))
    z = np.full((240, 400), ORIGIN_M[2], np.float32)  # 1 m cells from (x0 - 100, y0 + 120)
    write_tif(root / "dsm.tif", z, from_origin(ORIGIN_M[0] - 100, ORIGIN_M[1] + 120, 1, 1))
    (root / "tle.txt").write_text("".join(s.read_text() for s in SETS))
    toml = root / "project.toml"
    toml.write_text(toml.read_text()
                    .replace("[forecast]\n", "[forecast]\nmax_distance_m = 100.0\nazimuth_step_deg = 6.0\n"
                             "start_utc = 2022-02-04T06:00:00Z\nend_utc = 2022-02-04T09:00:00Z\nstep_s = 1800\n")
                    .replace('mode = "visual"\n', 'mode = "visual"\nsource = "manual"\n'))
    assert main(["forecast", str(root)]) == 0
    assert main(["build-map", str(root), "--segment", "seg-t", "--drive", "mapping", "--spacing-m", "1.0",
                 "--quiet"]) == 0
    (root / "qa").mkdir(exist_ok=True)
    (root / "qa" / "report.json").write_text(json.dumps(
        {"verdict": "ready", "segments": [{"id": "seg-t", "verdict": "ready", "reasons": []}]}))
    return root


def test_sfm_pack_to_autoware_folder(street, tmp_path):
    import open3d as o3d

    out = tmp_path / "aw"
    assert main(["export", str(street), "--format", "autoware", "-o", str(out)]) == 0
    pack = MapPack.open(street / "maps" / "seg-t")
    _, _, tiles = read_tile_metadata(out / "pointcloud_map_metadata.yaml")
    n = sum(len(o3d.io.read_point_cloud(str(out / "pointcloud_map" / t)).points) for t in tiles)
    assert n == pack.manifest["counts"]["points"] > 500
    # the SfM points lie on the street's facades, so in the map frame they span the mapped stretch
    xyz = np.concatenate([np.asarray(o3d.io.read_point_cloud(str(out / "pointcloud_map" / t)).points) for t in tiles])
    assert np.ptp(xyz[:, 0]) > 20


def test_sfm_pack_bundle_round_trip(street, tmp_path):
    archive = tmp_path / "street.zip"
    assert main(["export", str(street), "--format", "bundle", "-o", str(archive)]) == 0
    dest = tmp_path / "imported"
    assert main(["import-bundle", str(archive), str(dest)]) == 0
    assert Project.load(dest).model.segment("seg-t").source == "manual"
    assert MapPack.open(dest / "maps" / "seg-t").manifest == MapPack.open(street / "maps" / "seg-t").manifest
    shutil.rmtree(dest)
