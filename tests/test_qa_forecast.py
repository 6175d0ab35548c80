"""`geoloc-studio qa` on a small real project: a real forecast of a 400 m route with a 100 m canyon,
GNSS-only drives (real MCAP) whose fix quality along the route is known, no map pack yet."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from geoloc_studio.cli.main import main
from geoloc_studio.forecast import run_forecast
from geoloc_studio.project import Project
from geoloc_studio.qa import QaConfig, build_report, write_report
from qa_fixtures import at, expected_confusion, register_drive, write_gnss_drive
from terrain_fixtures import X0, Y0
from test_forecast_pipeline import SETS, make_project

pytestmark = pytest.mark.skipif(not SETS, reason="shared element sets not present")

SIGMA_BAD = (97.5, 132.5)  # chainage where the morning drive reports 3 m sigma: forecast GNSS, drive bad
NO_FIX = (257.5, 342.5)  # in the canyon (forecast segment seg-001 is 242.5-352.5 m): no fix


def morning_quality(s: float) -> tuple[int, float]:
    if NO_FIX[0] <= s < NO_FIX[1]:
        return -1, math.nan
    if SIGMA_BAD[0] <= s < SIGMA_BAD[1]:
        return 0, 3.0
    return 2, 0.02


@pytest.fixture(scope="module")
def canyon(tmp_path_factory):
    root = tmp_path_factory.mktemp("qa") / "proj"
    project = make_project(root)
    forecast = run_forecast(project)
    (root / "drives").mkdir()
    start = (X0, Y0 + 249.5)  # the route's start
    counts = write_gnss_drive(root / "drives" / "morning.mcap", start, at(9), 400.0, morning_quality, jump_at_m=50.0)
    write_gnss_drive(root / "drives" / "nextday.mcap", start, at(9, day=6), 400.0, lambda s: (2, 0.02))
    register_drive(project, root / "drives" / "morning.mcap", "morning")
    register_drive(Project.load(root), root / "drives" / "nextday.mcap", "nextday")
    return Project.load(root), forecast, counts


def _drive(report, name):
    return next(d for d in report.drives if d.drive == name)


def test_confusion_counts_of_a_constructed_drive(canyon):
    project, forecast, counts = canyon
    report = build_report(project)
    c = _drive(report, "morning")
    assert c.status == "compared"
    assert c.epochs_utc == ["2022-02-04T09:00:00Z"] and c.max_epoch_offset_s <= 40.0
    assert c.fixes == c.fixes_compared == counts["fixes"] == 401
    # fix level: the no-fix messages, the 3 m sigmas at 98..132 m, the one displaced fix (away and back)
    assert c.bad_fixes == {"no_fix": counts["no_fix"], "sigma": 35, "jump": 2, "any": counts["no_fix"] + 35 + 2}
    ch = forecast.chainage_m
    bad = ((ch >= 100) & (ch <= 130)) | ((ch >= 260) & (ch <= 340))
    expected, denied = expected_confusion(forecast, 12, bad)  # epoch 12 = 09:00
    assert c.samples_compared == forecast.n_samples == 81
    assert c.confusion == expected
    # the canyon is forecast denied and the sigma-bad stretch is open street, so:
    assert denied[(ch >= 270) & (ch <= 330)].all() and not denied[(ch >= 100) & (ch <= 130)].any()
    canyon_surprise = int((bad & ~denied & (ch > 200)).sum())  # the receiver lost lock where a fix was forecast
    assert c.confusion["forecast_gnss"]["drive_bad"] == 7 + canyon_surprise
    assert c.agreement == pytest.approx(float((denied == bad).mean()))
    # the sigma-bad stretch is where the forecast expected a fix and no visual segment lies
    assert [(m["start_m"], m["end_m"], m["samples"]) for m in c.missed] == [(100.0, 130.0, 7)]
    assert any("GNSS bad over 100-130 m" in w for w in report.warnings)
    seg = next(s for s in c.stretches if s["mode"] == "visual")
    inside = (ch >= seg["start_m"]) & (ch <= seg["end_m"])
    assert seg["samples"] == int(inside.sum())
    assert seg["agreement"] == pytest.approx(float((denied[inside] == bad[inside]).mean()))
    gnss = [s for s in c.stretches if s["mode"] == "gnss"]
    assert [s["start_m"] for s in gnss] == [0.0, seg["end_m"]]


def test_a_drive_outside_the_forecast_window_is_not_compared(canyon):
    project, _, _ = canyon
    c = _drive(build_report(project), "nextday")
    assert c.status == "outside-window" and c.confusion == {} and c.agreement is None
    assert "outside the forecast window (2022-02-04T06:00:00Z .. 2022-02-04T12:00:00Z)" in c.message


def test_a_looser_sigma_rule_changes_the_counts(canyon):
    project, _, _ = canyon
    strict = _drive(build_report(project), "morning")
    loose = _drive(build_report(project, config=QaConfig(bad_sigma_h_m=5.0)), "morning")
    assert loose.bad_fixes["sigma"] == 0 and loose.missed == []
    assert loose.confusion["forecast_gnss"]["drive_bad"] == strict.confusion["forecast_gnss"]["drive_bad"] - 7
    assert "exceeds 5 m" in QaConfig(bad_sigma_h_m=5.0).bad_rule()


def test_cli_json_verdict_files_and_exit_code(canyon, capsys):
    project, _, _ = canyon
    assert main(["qa", str(project.root), "--json"]) == 1  # seg-001 has no map pack
    out = capsys.readouterr()
    doc = json.loads(out.out)
    assert doc["schema_version"] == 1 and doc["project"] == "mini" and doc["verdict"] == "needs work"
    assert doc["segments_source"] == "forecast proposals"
    seg = doc["segments"][0]
    assert seg["id"] == "seg-001" and seg["verdict"] == "needs work"
    assert seg["reasons"][0].startswith("map pack: no map pack at maps/seg-001")
    assert "geoloc-studio build-map" in seg["reasons"][0]
    assert "geoloc-studio relocalise" in seg["relocalisation"]["message"]
    fvd = doc["forecast_vs_drives"]
    assert fvd["available"] is True and "no position" in fvd["rule"]
    morning = next(d for d in fvd["drives"] if d["drive"] == "morning")
    assert morning["confusion"]["forecast_gnss"]["drive_bad"] >= 7
    assert len(morning["samples"]["chainage_m"]) == morning["samples_compared"] == 81
    qa = project.root / "qa"
    assert json.loads((qa / "report.json").read_text()) == doc
    assert (qa / "report.md").read_text().startswith("# QA report: mini — **needs work**")
    assert "report: qa/report.html" in out.err


def test_html_is_self_contained(canyon):
    project, _, _ = canyon
    paths = write_report(build_report(project))
    html = paths["html"].read_text()
    assert html.startswith("<!doctype html>") and html.count("<svg") >= 2  # legend + the drive strip
    stripped = html.replace('xmlns="http://www.w3.org/2000/svg"', "")
    for needle in ("http://", "https://", "<script", "<link", "src=", "url("):
        assert needle not in stripped
    assert "forecast denied" in html and "agreement" in html


def test_usage_errors_exit_2(canyon, tmp_path, capsys):
    project, _, _ = canyon
    root = str(project.root)
    assert main(["qa", root, "--drive", "nope"]) == 2
    assert "no drive 'nope'" in capsys.readouterr().err
    assert main(["qa", root, "-o", str(tmp_path / "report.txt")]) == 2
    assert main(["qa", str(tmp_path / "absent")]) == 2
    (tmp_path / "folder.html").mkdir()
    assert main(["qa", root, "-o", str(tmp_path / "folder.html")]) == 2
    assert main(["qa", root, "-o", str(tmp_path / "out" / "r.html")]) == 1
    assert {p.name for p in (tmp_path / "out").iterdir()} == {"r.html", "r.md", "r.json"}
    # A project file that cannot be read makes no report: 2, not the 1 that means "needs work".
    broken = tmp_path / "broken"
    shutil.copytree(project.root, broken, ignore=shutil.ignore_patterns("qa"))
    (broken / "project.toml").write_text("name = 'x'\n[inputs\n")
    capsys.readouterr()
    assert main(["qa", str(broken)]) == 2
    assert f"no report: {broken / 'project.toml'}: not valid TOML" in capsys.readouterr().err
    assert not (broken / "qa").exists()


def test_without_a_current_forecast_the_drives_are_not_compared(canyon, tmp_path):
    project, _, _ = canyon
    copy = tmp_path / "copy"
    shutil.copytree(project.root, copy)
    p = Project.load(copy)
    p.model.forecast.elevation_cutoff_deg = 15.0  # the cached forecast no longer matches
    p.save()
    report = build_report(copy)
    assert report.forecast["available"] is False and report.drives == []
    assert "run `geoloc-studio forecast" in report.forecast["message"]
    assert report.to_dict()["forecast_vs_drives"]["drives"] == []


def test_a_drive_without_rtk_is_placed_by_its_own_good_fixes(canyon, tmp_path):
    """A plain receiver (status fix, 0.7 m sigma, never RTK; 3 m sigma over its first 32 m) is
    compared: its fixes are put on the route between the fixes QA calls good, not only between
    RTK-grade ones, and the bad fixes before the first good one at their own foot (the sample's
    Foxglove clip, 0.5-4 m fixes, was once 'not placed on the route' at all)."""
    project, forecast, _ = canyon
    copy = tmp_path / "plain"
    shutil.copytree(project.root, copy)

    def plain(s: float) -> tuple[int, float]:
        if NO_FIX[0] <= s < NO_FIX[1]:
            return -1, math.nan
        return (0, 3.0) if s < 32.5 else (0, 0.7)

    write_gnss_drive(copy / "drives" / "plain.mcap", (X0, Y0 + 249.5), at(9), 400.0, plain)
    register_drive(Project.load(copy), copy / "drives" / "plain.mcap", "plain")
    c = _drive(build_report(copy), "plain")
    assert c.status == "compared" and c.fixes == c.fixes_compared == 401
    ch = forecast.chainage_m
    expected, _ = expected_confusion(forecast, 12, (ch <= 30) | ((ch >= 260) & (ch <= 340)))
    assert c.samples_compared == forecast.n_samples and c.confusion == expected


def test_jump_rule_on_its_own():
    from geoloc_studio.qa.drivefixes import jumps

    t = np.arange(30) * 0.1
    x = t * 10.0
    y = np.zeros(30)
    y[10] = 5.0  # one outlier
    y[20:] = 3.0  # a step that stays (multipath bias)
    flagged = np.flatnonzero(jumps(t, x, y, np.ones(30, bool), QaConfig()))
    assert flagged.tolist() == [10, 11, 20]


def test_a_hand_edited_run_file_is_reported_not_fatal(canyon, tmp_path):
    project, _, _ = canyon
    copy = tmp_path / "edited"
    shutil.copytree(project.root, copy)
    runs = copy / "qa" / "relocalise"
    runs.mkdir(parents=True, exist_ok=True)
    (runs / "seg-001--morning.json").write_text(json.dumps({"drive": "morning", "frames": [{"x": 1}], "summary": {}}))
    seg = build_report(copy).segments[0]
    assert seg.reloc.status == "unreadable" and "qa/relocalise/seg-001--morning.json" in seg.reloc.message
    (runs / "seg-001--morning.json").write_text("{not json")
    seg = build_report(copy).segments[0]
    assert seg.reloc.status == "unreadable" and "relocalisation result unreadable" in seg.reloc.message
    assert seg.verdict == "needs work"


def test_no_segments_without_a_forecast_is_not_ready(canyon, tmp_path, capsys):
    project, _, _ = canyon
    copy = tmp_path / "fresh"
    shutil.copytree(project.root, copy, ignore=shutil.ignore_patterns("cache"))
    assert main(["qa", str(copy)]) == 1
    assert "project: no segments and no current forecast" in capsys.readouterr().out
    (copy / "cache").mkdir()
    shutil.copy(project.root / "cache" / "forecast.npz", copy / "cache")
    report = build_report(copy)  # the forecast is back: its proposal is checked
    assert report.reasons == [] and [s.id for s in report.segments] == ["seg-001"]


def test_forecast_unknown_samples_are_their_own_row_and_outside_the_agreement(tmp_path):
    """A real partial DSM: the tile starts 30 m east of the route's start, so the west samples'
    rays leave it where the 70 m walls' height could hide something: forecast unknown, never denied."""
    import rasterio

    from terrain_fixtures import write_tif

    root = tmp_path / "proj"
    project = make_project(root)
    with rasterio.open(root / "dsm.tif") as ds:
        z, t = ds.read(1), ds.transform
    cut = 180  # columns: X0 - 150 + 180 = X0 + 30
    write_tif(root / "dsm.tif", z[:, cut:], rasterio.Affine(t.a, t.b, t.c + cut * t.a, t.d, t.e, t.f))
    project = Project.load(root)
    forecast = run_forecast(project, use_cache=False)
    assert forecast.unknown.any() and not forecast.unknown.all()
    (root / "drives").mkdir()
    write_gnss_drive(root / "drives" / "morning.mcap", (X0, Y0 + 249.5), at(9), 400.0, morning_quality, jump_at_m=50.0)
    register_drive(project, root / "drives" / "morning.mcap", "morning")
    report = build_report(Project.load(root))
    c = _drive(report, "morning")
    ch = forecast.chainage_m
    bad = ((ch >= 100) & (ch <= 130)) | ((ch >= 260) & (ch <= 340))
    expected, denied = expected_confusion(forecast, 12, bad)
    assert c.confusion == expected
    unknown = ~denied & forecast.unknown
    row = c.confusion["forecast_unknown"]
    assert row["drive_bad"] + row["drive_good"] == c.samples_unknown == int(unknown.sum()) > 0
    # the unknown samples are not counted as denied, and the agreement is over the others only
    assert c.confusion["forecast_denied"]["drive_good"] + c.confusion["forecast_denied"]["drive_bad"] == int(denied.sum())
    assert c.agreement == pytest.approx(float((denied == bad)[~unknown].mean()))
    assert not any(unknown[(ch >= m["start_m"]) & (ch <= m["end_m"])].any() for m in c.missed)
    assert "left out of the agreement" in report.forecast["fix_rule"]
    paths = write_report(report)
    md, html = paths["md"].read_text(), paths["html"].read_text()
    assert f"| forecast unknown (not in agreement) | {row['drive_bad']} | {row['drive_good']} |" in md
    assert f"{c.samples_unknown} forecast unknown left out" in md and "forecast unknown" in html
    assert "?" in md.split("forecast    ")[1].splitlines()[0]  # the strip marks the unknown stretch
    data = json.loads(paths["json"].read_text())
    drive = next(d for d in data["forecast_vs_drives"]["drives"] if d["drive"] == "morning")
    assert drive["confusion"]["forecast_unknown"] == row and drive["samples_unknown"] == c.samples_unknown
