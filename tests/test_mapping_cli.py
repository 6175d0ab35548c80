"""`geoloc-studio build-map` / `relocalise` on a small generated project with real MCAP drives."""

from __future__ import annotations

import json

import pytest

from geoloc_studio.cli.main import main
from geoloc_studio.mapping.mappack import MapPack
from geoloc_studio.mapping.relocalise import load_run, saved_runs
from geoloc_studio.project import Project
from mapping_fixtures import Street, write_project

pytestmark = pytest.mark.slow


def test_build_map_then_relocalise_the_qa_drive(tmp_path, capsys):
    write_project(tmp_path, Street(length_m=60))
    assert main(["build-map", str(tmp_path), "--segment", "seg-t", "--drive", "mapping", "--spacing-m", "1.0",
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "seg-t: map pack maps/seg-t:" in out and "residual to GNSS" in out
    build = Project.load(tmp_path).model.map_builds[0]
    assert (build.segment_id, build.drive, build.status, build.map_pack) == ("seg-t", "mapping", "done", "maps/seg-t")
    assert build.stats["points"] == MapPack.open(tmp_path / "maps" / "seg-t").manifest["counts"]["points"]
    assert (tmp_path / "cache" / "mapping" / "seg-t--mapping" / "build.log").read_text().count("mappack: done") == 1

    # A rerun finds every stage done.
    assert main(["build-map", str(tmp_path), "--all", "--drive", "mapping", "--spacing-m", "1.0", "--quiet"]) == 0
    assert "skipped: keyframes, sfm, georef, cleanup, mappack" in capsys.readouterr().out

    assert main(["relocalise", str(tmp_path), "--segment", "seg-t", "--drive", "qa", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["reference"] == "drives/qa.gt.csv"
    assert doc["summary"]["success_rate"] >= 0.9
    assert doc["summary"]["median_error_m"] < 0.1
    assert len(doc["frames"]) == doc["summary"]["frames"] >= 10
    # every relocalised frame says how it was placed, and the summary counts them
    how = [f["placed_by"] for f in doc["frames"] if f["success"]]
    assert set(how) <= {"sift", "tracked"} and sum(doc["summary"]["placed_by"].values()) == len(how)
    assert main(["relocalise", str(tmp_path), "--segment", "seg-t", "--drive", "qa", "--track-every", "0",
                 "--quiet"]) == 0
    assert "placed by" not in capsys.readouterr().out  # SIFT on every frame: nothing tracked to report
    assert set(load_run(Project.load(tmp_path), "seg-t", "qa")["summary"]["placed_by"]) == {"sift"}
    assert main(["relocalise", str(tmp_path), "--segment", "seg-t", "--drive", "qa", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)

    # The run is kept for the viewer and the QA report, tied to the pack it was made against.
    saved = load_run(Project.load(tmp_path), "seg-t", "qa")
    assert saved["summary"] == doc["summary"] and saved["stale"] is False
    assert [r["drive"] for r in saved_runs(Project.load(tmp_path), "seg-t")] == ["qa"]


def test_build_map_errors_name_the_problem(tmp_path, capsys):
    write_project(tmp_path, Street(length_m=60))
    assert main(["build-map", str(tmp_path), "--segment", "seg-x", "--drive", "mapping", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "no segment 'seg-x'" in err
    assert Project.load(tmp_path).model.map_builds[0].status == "failed"
