"""Export on incomplete projects and awkward outputs: it says what to run first, never leaves a
half-written file, writes devices and FIFOs in place, and never replaces what is not its own."""

from __future__ import annotations

import os
import shutil
import stat
import threading
from pathlib import Path

import pytest

from export_fixtures import SETS, forecast, make_project, write_pack, write_qa_report
from geoloc_studio.cli.main import main

pytestmark = pytest.mark.skipif(not SETS, reason="shared element sets not present")
X0, Y0 = 530000.0, 181000.0


@pytest.fixture(scope="module")
def stages(tmp_path_factory):
    """The same project at three stages: no forecast, forecast only, forecast + pack + QA."""
    base = tmp_path_factory.mktemp("stages")
    bare = base / "bare"
    make_project(bare, "EPSG:27700", X0, Y0)
    forecasted = base / "forecasted"
    shutil.copytree(bare, forecasted)
    project = forecast(forecasted)
    done = base / "done"
    shutil.copytree(forecasted, done)
    seg = next(s for s in project.model.segments if s.mode == "visual")
    from geoloc_studio.project import Project

    write_pack(Project.load(done), seg.id, X0, Y0)
    write_qa_report(Project.load(done), {seg.id: "ready"})
    return {"bare": bare, "forecasted": forecasted, "done": done, "seg": seg.id}


def copy(stages, name, tmp_path) -> Path:
    dest = tmp_path / name
    shutil.copytree(stages[name], dest)
    return dest


def test_no_forecast_says_run_forecast(stages, tmp_path, capsys):
    out = tmp_path / "x.gpkg"
    assert main(["export", str(stages["bare"]), "--format", "gpkg", "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "no forecast yet; run `geoloc-studio forecast" in err and not out.exists()


def test_outdated_forecast_says_run_forecast(stages, tmp_path, capsys):
    root = copy(stages, "forecasted", tmp_path)
    toml = root / "project.toml"
    toml.write_text(toml.read_text().replace("step_s = 900", "step_s = 600"))
    assert main(["export", str(root), "--format", "csv", "-o", "-"]) == 1
    assert "out of date" in capsys.readouterr().err


def test_missing_pack_and_qa(stages, tmp_path, capsys):
    import pyogrio

    root, seg = stages["forecasted"], stages["seg"]
    gpkg = tmp_path / "m.gpkg"
    assert main(["export", str(root), "--format", "gpkg", "-o", str(gpkg)]) == 0
    err = capsys.readouterr().err
    assert f"segment {seg}: map pack missing" in err and "(recorded in the export)" in err  # not fatal here
    assert "no QA report" in err and "geoloc-studio qa" in err
    modes = pyogrio.read_dataframe(gpkg, layer="route_modes")
    row = modes[modes["id"] == seg].iloc[0]
    assert row["map_pack_status"].startswith(f"missing: run `geoloc-studio build-map {root} --segment {seg} --drive <drive>`")
    # the survey drive has GNSS but no camera frames: no drive can build this segment yet
    assert "the project's drives, survey, do not cover it; add one with `geoloc-studio drive add" in row["map_pack_status"]
    assert row["qa_verdict"] in ("", None)

    aw = tmp_path / "aw"
    assert main(["export", str(root), "--format", "autoware", "-o", str(aw)]) == 1
    err = capsys.readouterr().err
    assert f"segment {seg}: map pack missing: run `geoloc-studio build-map" in err and "--allow-incomplete" in err
    assert not aw.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".aw")]
    assert main(["export", str(root), "--format", "autoware", "-o", str(aw), "--allow-incomplete"]) == 0
    assert "left out: --allow-incomplete" in capsys.readouterr().err
    assert (aw / "lanelet2_map.osm").is_file() and not list((aw / "pointcloud_map").iterdir())

    done = stages["done"]
    no_qa = copy(stages, "done", tmp_path)
    (no_qa / "qa" / "report.json").unlink()
    assert main(["export", str(no_qa), "--format", "bundle", "-o", str(tmp_path / "b.zip")]) == 1
    assert "run `geoloc-studio qa" in capsys.readouterr().err and not (tmp_path / "b.zip").exists()
    assert main(["export", str(done), "--format", "bundle", "-o", str(tmp_path / "b.zip")]) == 0


def test_corrupt_and_stale_packs(stages, tmp_path, capsys):
    root, seg = copy(stages, "done", tmp_path), stages["seg"]
    tile = sorted((root / "maps" / seg / "tiles").glob("*.pcd"))[0]
    data = bytearray(tile.read_bytes())
    data[-1] ^= 0xFF
    tile.write_bytes(bytes(data))
    assert main(["export", str(root), "--format", "bundle", "-o", str(tmp_path / "b.zip")]) == 1
    err = capsys.readouterr().err
    assert "map pack corrupt" in err and "checksum mismatch" in err

    root2 = copy(stages, "done", tmp_path / "2")
    toml = root2 / "project.toml"
    text = toml.read_text()
    assert "end_m = 222.5" in text
    toml.write_text(text.replace("end_m = 222.5", "end_m = 230.0"))
    assert main(["export", str(root2), "--format", "autoware", "-o", str(tmp_path / "aw")]) == 1
    assert "map pack stale: built for 117.5-222.5 m" in capsys.readouterr().err


def test_existing_output_is_replaced_atomically(stages, tmp_path, monkeypatch):
    out = tmp_path / "modes.geojson"
    out.write_text("old")
    out.chmod(0o640)
    assert main(["export", str(stages["done"]), "--format", "geojson", "-o", str(out)]) == 0
    assert out.read_text().startswith('{"type":"FeatureCollection"') and stat.S_IMODE(out.stat().st_mode) == 0o640

    gpkg = tmp_path / "modes.gpkg"
    gpkg.write_bytes(b"previous export")
    from geoloc_studio.export import layers

    def broken(ctx):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(layers, "drives", broken)
    with pytest.raises(RuntimeError, match="disk on fire"):
        main(["export", str(stages["done"]), "--format", "gpkg", "-o", str(gpkg)])
    assert gpkg.read_bytes() == b"previous export"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["modes.geojson", "modes.gpkg"]  # no temp file left


def test_symlink_device_fifo_and_folder_targets(stages, tmp_path, capsys):
    real = tmp_path / "real.csv"
    real.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    assert main(["export", str(stages["done"]), "--format", "csv", "-o", str(link)]) == 0
    assert link.is_symlink() and real.read_text().startswith("id,kind,mode")

    device = tmp_path / "null"  # our own null device: the test must not lean on the machine's /dev/null
    try:
        os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except PermissionError:
        device = Path(os.devnull)
    assert stat.S_ISCHR(device.stat().st_mode)
    assert main(["export", str(stages["done"]), "--format", "kml", "-o", str(device)]) == 0
    assert stat.S_ISCHR(device.stat().st_mode)  # written into, not replaced

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()))
    reader.start()
    assert main(["export", str(stages["done"]), "--format", "csv", "-o", str(fifo)]) == 0
    reader.join(timeout=30)
    assert got and got[0].startswith("id,kind,mode") and stat.S_ISFIFO(fifo.stat().st_mode)

    capsys.readouterr()
    assert main(["export", str(stages["done"]), "--format", "csv", "-o", str(tmp_path)]) == 1
    assert "is a folder" in capsys.readouterr().err


def test_stdout_only_for_text_and_usage_errors(stages, capsys):
    assert main(["export", str(stages["done"]), "--format", "lanelet2", "-o", "-"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("<?xml") and "Lanelet2 OSM:" in captured.err
    assert main(["export", str(stages["done"]), "--format", "gpkg", "-o", "-"]) == 2
    assert "cannot go to stdout" in capsys.readouterr().err
    assert main(["export", str(stages["done"]), "--format", "shp", "-o", "x"]) == 2
    assert "no export format 'shp'; installed: autoware, bundle, csv, geojson, gpkg, kml, lanelet2" in \
        capsys.readouterr().err
    assert main(["export", str(stages["done"]), "-o", "x"]) == 2


def test_folder_export_replaces_only_its_own(stages, tmp_path, capsys):
    mine = tmp_path / "aw"
    assert main(["export", str(stages["done"]), "--format", "autoware", "-o", str(mine)]) == 0
    (mine / "pointcloud_map" / "stray.pcd").write_text("left from an old export")
    assert main(["export", str(stages["done"]), "--format", "autoware", "-o", str(mine)]) == 0
    assert not (mine / "pointcloud_map" / "stray.pcd").exists()

    foreign = tmp_path / "maps-of-someone"
    foreign.mkdir()
    (foreign / "theirs.osm").write_text("keep me")
    assert main(["export", str(stages["done"]), "--format", "autoware", "-o", str(foreign)]) == 1
    assert "was not written by `geoloc-studio export`" in capsys.readouterr().err
    assert os.listdir(foreign) == ["theirs.osm"]


def test_qa_verdict_of_a_rebuilt_pack_is_stale(stages, tmp_path):
    import pyogrio

    from geoloc_studio.project import Project

    root, seg = copy(stages, "done", tmp_path), stages["seg"]
    write_qa_report(Project.load(root), {seg: "ready"}, checked_pack_utc="2020-01-01T00:00:00+00:00")
    gpkg = tmp_path / "s.gpkg"
    assert main(["export", str(root), "--format", "gpkg", "-o", str(gpkg)]) == 0
    row = pyogrio.read_dataframe(gpkg, layer="route_modes").set_index("id").loc[seg]
    assert row["qa_verdict"] == "stale" and "after the QA report checked it (2020-01-01" in row["qa_reasons"]
