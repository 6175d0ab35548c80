"""The viewer's scene from a real map pack (pycolmap build of the generated street) and a real
saved relocalisation run of the second drive."""

from __future__ import annotations

import numpy as np
import pytest

from geoloc_studio.cli.main import main
from geoloc_studio.mapping.mappack import MapPack
from geoloc_studio.project import Project
from geoloc_studio.viewer.scene import build_scene
from mapping_fixtures import ORIGIN_M, Street, write_project

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    root = tmp_path_factory.mktemp("street")
    write_project(root, Street(length_m=60))
    assert main(["build-map", str(root), "--segment", "seg-t", "--drive", "mapping", "--spacing-m", "1.0", "--quiet"]) == 0
    assert main(["relocalise", str(root), "--segment", "seg-t", "--drive", "qa", "--json"]) == 0
    return Project.load(root)


def test_scene_of_a_real_pack_and_run(project):
    warned = []
    scene = build_scene(project, warn=warned.append)
    # the fixture lists a dsm.tif it never writes: named, and the route is drawn flat
    assert len(warned) == 1 and "dsm.tif" in warned[0] and "route heights unknown" in warned[0]
    pack = MapPack.open(project.root / "maps" / "seg-t")
    (layer,) = scene.packs
    assert layer.points == pack.manifest["counts"]["points"] == layer.manifest_points
    assert len(layer.tiles) == pack.manifest["counts"]["tiles"]
    assert len(layer.keyframes.names) == pack.manifest["counts"]["keyframes"]
    pts = np.concatenate([t.points for t in layer.tiles]).astype(np.float64) + scene.origin_m
    truth = pack.load().points_m
    assert np.abs(np.sort(pts, axis=0) - np.sort(truth, axis=0)).max() < 1e-3
    # keyframe centres lie on the mapping drive's lane, 1.8 m right of the street's centre line, at camera height
    kf = layer.keyframes.positions.astype(np.float64) + scene.origin_m
    assert np.median(np.abs(kf[:, 1] - (ORIGIN_M[1] - 1.8))) < 0.3
    assert np.median(np.abs(kf[:, 2] - (ORIGIN_M[2] + 1.6))) < 0.3

    (qa,) = scene.qa
    assert qa.drive == "qa" and not qa.stale
    assert qa.success.sum() == qa.summary["succeeded"] >= 0.9 * len(qa.success)
    ok = qa.success
    err = np.linalg.norm(qa.positions[ok].astype(np.float64) - qa.reference[ok], axis=1)
    # the saved errors are the drawn distances (NaN both where the reference does not reach a frame)
    assert np.isfinite(err).sum() >= 10
    assert np.allclose(err, qa.error_m[ok], atol=2e-3, equal_nan=True)
