"""The QA report on a real small map pack: the street of ``mapping_fixtures`` built with pycolmap,
its QA drive relocalised; then the pack edited, corrupted, outgrown by its segment."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from geoloc_studio.cli.main import main
from geoloc_studio.mapping.relocalise import relocalise_project
from geoloc_studio.project import Project
from geoloc_studio.qa import QaConfig, build_report, write_report
from geoloc_studio.qa.coverage import chainage_coverage, keyframe_coverage
from geoloc_studio.qa.reloc import _pick
from mapping_fixtures import Street, write_project

SEGMENT = (40.0, 60.0)  # chainage; the mapping drive covers 30-72 m, the QA drive 31.3-70 m


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("qa-street") / "street"
    write_project(root, Street(length_m=60), segment=SEGMENT)
    assert main(["build-map", str(root), "--segment", "seg-t", "--drive", "mapping", "--spacing-m", "1.0",
                 "--quiet"]) == 0
    assert main(["relocalise", str(root), "--segment", "seg-t", "--drive", "qa"]) == 0
    return root


def _copy(built, tmp_path, name="copy"):
    dest = tmp_path / name
    shutil.copytree(built, dest)
    return dest


@pytest.mark.slow
def test_built_and_relocalised_segment_is_ready(built, capsys):
    capsys.readouterr()
    assert main(["qa", str(built), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["verdict"] == "ready"
    seg = doc["segments"][0]
    assert seg["id"] == "seg-t" and seg["verdict"] == "ready" and seg["reasons"] == []
    pack = seg["map_pack"]
    assert pack["valid"] and pack["matches_segment"] and pack["source_drive"] == "mapping"
    assert pack["bytes_per_100m"] == pytest.approx(pack["bytes_total"] / pack["mapped_length_m"] * 100)
    assert pack["vs_servcity"] == pytest.approx(pack["bytes_per_100m"] / 1e6 / 30.0)
    cov = seg["coverage"]
    assert cov["share"] == 1.0 and cov["gaps"] == [] and cov["keyframes_in_segment"] >= 15
    assert cov["mapped_start_m"] < SEGMENT[0] and cov["mapped_end_m"] > SEGMENT[1]
    dens = seg["density"]
    assert sum(dens["points_per_bin"]) <= dens["total_points"] == pack["points"]
    assert dens["min_per_bin"] > 0 and dens["bin_m"] == 10.0
    r = seg["relocalisation"]
    run = json.loads((built / "qa" / "relocalise" / "seg-t--qa.json").read_text())
    assert r["status"] == "ok" and r["drive"] == "qa"
    assert r["tried"] == run["summary"]["frames"] and r["relocalised"] == run["summary"]["succeeded"]
    assert r["reference"]["kind"] == "file" and r["reference"]["source"] == "drives/qa.gt.csv"
    assert r["errors"]["median_m"] == pytest.approx(run["summary"]["median_error_m"])
    assert r["errors"]["median_m"] < 0.1
    # the QA drive's fixes are RTK only in the margins: some frames have a GNSS reference, not all
    assert 0 < r["gnss_reference_frames"] < r["tried"]
    assert doc["forecast_vs_drives"]["available"] is False  # the fixture has no DSM or elements


@pytest.mark.slow
def test_segment_grown_past_the_map_has_a_known_gap(built, tmp_path):
    root = _copy(built, tmp_path)
    project = Project.load(root)
    project.model.segments[0].end_m = 95.0
    project.save()
    report = build_report(root)
    seg = report.segments[0]
    c = seg.coverage
    # keyframes end near chainage 72 (local x 42): covered up to ~77 m, a gap from there to 95 m
    assert len(c.gaps) == 1 and c.gaps[0].end_m == 95.0
    assert c.gaps[0].start_m == pytest.approx(c.mapped_end_m + 4.7, abs=0.6)
    assert c.share == pytest.approx((c.gaps[0].start_m - 40.0) / 55.0, abs=0.01)
    assert seg.verdict == "needs work" and report.exit_code == 1
    assert any(r.startswith("map pack was built for 40.0-60.0 m") for r in seg.reasons)
    assert any(r.startswith("coverage ") for r in seg.reasons)
    assert any("gaps longer than 10 m" in r for r in seg.reasons)


@pytest.mark.slow
def test_corrupt_tile_and_stale_run(built, tmp_path):
    root = _copy(built, tmp_path, "corrupt")
    tile = sorted((root / "maps" / "seg-t" / "tiles").glob("*.pcd"))[0]
    data = bytearray(tile.read_bytes())
    data[-1] ^= 0xFF
    tile.write_bytes(bytes(data))
    seg = build_report(root).segments[0]
    assert seg.pack.present and not seg.pack.valid and "checksum mismatch" in seg.pack.error
    assert seg.reasons[0].startswith(f"map pack: maps/seg-t/tiles/{tile.name}: checksum mismatch")

    root = _copy(built, tmp_path, "rebuilt")
    manifest = root / "maps" / "seg-t" / "manifest.json"
    doc = json.loads(manifest.read_text())
    doc["created_utc"] = "2030-01-01T00:00:00+00:00"  # as a rebuild would: the run no longer describes it
    manifest.write_text(json.dumps(doc, indent=1))
    seg = build_report(root).segments[0]
    assert seg.pack.valid and seg.reloc.status == "stale" and seg.reloc.stale_runs == ["qa"]
    assert seg.verdict == "needs work" and "earlier build of the pack" in seg.reasons[0]


@pytest.mark.slow
def test_error_against_the_drives_own_gnss_only_where_it_is_rtk(built, tmp_path):
    root = _copy(built, tmp_path, "no-gt")
    (root / "drives" / "qa.gt.csv").unlink()
    relocalise_project(Project.load(root), "seg-t", "qa")
    seg = build_report(root).segments[0]
    r = seg.reloc
    assert r.reference["kind"] == "drive-gnss" and 5 <= r.reference["frames"] <= r.gnss_reference_frames
    assert r.errors["median_h_m"] < 0.15 and "median_m" not in r.errors
    # a rule no fix of this drive meets (its RTK sigma is 0.02 m): no error figure at all
    seg = build_report(root, config=QaConfig(reference_max_sigma_h_m=0.01)).segments[0]
    assert seg.reloc.reference["kind"] == "none" and seg.reloc.errors is None
    assert "no usable reference" in seg.reloc.reference["note"] and "GNSS is poor" in seg.reloc.reference["note"]
    assert seg.verdict == "ready" and any("no usable reference" in n for n in seg.notes)
    html = write_report(build_report(root, config=QaConfig(reference_max_sigma_h_m=0.01)))["html"].read_text()
    assert "not measured (no usable reference)" in html


def test_coverage_of_a_known_gap():
    route = np.array([[0.0, 0.0], [200.0, 0.0]])
    ch = np.array([0.0, 200.0])
    kf = np.array([[x, 1.5] for x in np.r_[np.arange(40, 80, 1.0), np.arange(100, 160, 1.0)]])
    c = keyframe_coverage(kf, route, ch, 50.0, 150.0, 5.0)
    # 1.5 m off the route, 5 m reach: each keyframe covers +-4.77 m of chainage
    reach = np.sqrt(25 - 1.5 ** 2)
    assert len(c.gaps) == 1
    assert c.gaps[0].start_m == pytest.approx(79 + reach, abs=0.5) and c.gaps[0].end_m == pytest.approx(100 - reach, abs=0.5)
    assert c.share == pytest.approx(1 - (c.gaps[0].length_m - 0.5) / 100, abs=0.01)
    assert c.keyframes_in_segment == 81 and c.mapped_start_m == pytest.approx(40.0)
    empty = chainage_coverage(np.array([]), 0.0, 10.0, 5.0)
    assert empty.share == 0.0 and [(g.start_m, g.end_m) for g in empty.gaps] == [(0.0, 10.0)]


def test_which_saved_run_counts():
    runs = [{"drive": "mapping", "stale": False}, {"drive": "qa", "stale": True}, {"drive": "other", "stale": False}]
    assert _pick(runs, None, "mapping") == (runs[2], ["qa"], ["mapping"])
    assert _pick(runs, "qa", "mapping")[0] is None
    assert _pick(runs[:1], None, "mapping") == (None, [], ["mapping"])
