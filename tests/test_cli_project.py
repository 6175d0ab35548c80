"""`geoloc-studio new` and `check` on real files: a generated DSM, a route, real element sets."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin

from geoloc_studio.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
TLE = sorted((ROOT / "sample_projects" / "urban_canyon" / "tle").glob("*.txt"))


def write_dsm(path: Path, x0: float, y0: float, size_m: int, crs: str = "EPSG:27700") -> None:
    data = np.full((size_m, size_m), 12.0, dtype="float32")
    data[size_m // 3: size_m // 2, size_m // 3: size_m // 2] = 40.0  # one tall block
    with rasterio.open(path, "w", driver="GTiff", width=size_m, height=size_m, count=1, dtype="float32",
                       crs=crs, transform=from_origin(x0, y0 + size_m, 1.0, 1.0), nodata=-9999.0) as ds:
        ds.write(data, 1)


@pytest.fixture
def inputs(tmp_path):
    assert TLE, "the sample project's element sets are missing"
    data = tmp_path / "data"
    data.mkdir()
    write_dsm(data / "dsm.tif", 530000.0, 180000.0, 1400)
    (data / "route.csv").write_text("x,y\n530600,180600\n530800,180600\n530800,180800\n")
    for f in TLE:
        shutil.copy(f, data / f.name)
    return data


def new(tmp_path, inputs, *extra):
    args = ["new", str(tmp_path / "proj"), "--route", str(inputs / "route.csv"), "--dsm", str(inputs / "dsm.tif")]
    for f in sorted(inputs.glob("*.txt")):
        args += ["--tle", str(f)]
    return main(args + list(extra))


def test_new_then_check_ok(tmp_path, inputs, capsys):
    assert new(tmp_path, inputs) == 0
    text = (tmp_path / "proj" / "project.toml").read_text()
    assert 'crs = "EPSG:27700"' in text  # taken from the DSM
    # outside the project folder: stored absolute, so a moved project keeps its inputs (issue 12)
    assert f'dsm = ["{(inputs / "dsm.tif").resolve().as_posix()}"]' in text
    assert "start_utc = 2022-02-04T" in text  # from the element sets' epochs
    capsys.readouterr()
    assert main(["check", str(tmp_path / "proj")]) == 0
    out = capsys.readouterr().out
    assert "the DSM covers the route plus 500 m" in out
    assert "0 problem(s)" in out
    # The only warnings are honest ones: a few BeiDou/GLONASS element sets are days old.
    assert [w for w in out.splitlines() if "WARN" in w and "WARN elements" not in w] == []


def test_new_refuses_to_overwrite(tmp_path, inputs, capsys):
    assert new(tmp_path, inputs) == 0
    assert new(tmp_path, inputs) == 1
    assert "a project already exists here" in capsys.readouterr().err


def test_new_refuses_a_route_or_tile_it_cannot_read_and_writes_nothing(tmp_path, inputs, capsys):
    # Both made a project whose first `check` failed; the DSM was read only to pick the CRS.
    (inputs / "route.csv").write_text("x,y\n530600,180600\n")
    assert new(tmp_path, inputs) == 1
    err = capsys.readouterr().err
    assert "route.csv" in err and "\n)" not in err
    assert not (tmp_path / "proj").exists()
    (inputs / "route.csv").write_text("x,y\n530600,180600\n530800,180600\n")
    (inputs / "dsm.tif").write_text("not a raster")
    assert new(tmp_path, inputs, "--crs", "EPSG:27700") == 1
    assert "dsm.tif: not a readable raster" in capsys.readouterr().err
    assert not (tmp_path / "proj").exists()


def test_check_reports_each_problem_with_its_fix(tmp_path, inputs, capsys):
    assert new(tmp_path, inputs) == 0
    # The DSM stops 100 m from the route: its rays leave the DSM; a TLE line is corrupted.
    write_dsm(inputs / "dsm.tif", 530500.0, 180500.0, 400)
    tle = sorted(inputs.glob("gps*.txt"))[0]
    lines = tle.read_text().splitlines()
    lines[1] = lines[1][:-1] + str((int(lines[1][-1]) + 1) % 10)
    tle.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert main(["check", str(tmp_path / "proj")]) == 1
    out = capsys.readouterr().out
    assert "WARN coverage" in out and "samples whose rays leave the DSM early are reported as unknown" in out
    # the fix names the extent to request (DSM 530500..530900 x 180500..180900, route buffered by 500 m)
    assert "fix: request DSM tiles for the bbox 530100,180100,531300,181300 (working CRS)" in out
    assert f"FAIL elements  {tle}:2: bad TLE checksum" in out
    assert "1 problem(s)" in out


def test_check_route_outside_dsm_is_a_problem(tmp_path, inputs, capsys):
    assert new(tmp_path, inputs) == 0
    (inputs / "route.csv").write_text("x,y\n530600,180600\n540000,180600\n")
    capsys.readouterr()
    assert main(["check", str(tmp_path / "proj")]) == 1
    assert "m of the route lie outside the DSM" in capsys.readouterr().out


def test_broken_project_file_gets_precise_errors(tmp_path, inputs, capsys):
    assert new(tmp_path, inputs) == 0
    f = tmp_path / "proj" / "project.toml"
    f.write_text(f.read_text().replace("azimuth_step_deg = 2.0", "azimuth_step_deg = -2")
                 .replace("margin_m", "margn_m"))
    capsys.readouterr()
    assert main(["check", str(tmp_path / "proj")]) == 1
    err = capsys.readouterr().err
    # the whole path: with several projects open, "project.toml" alone does not say which
    assert f"{f}: forecast.azimuth_step_deg = -2: must be > 0 and divide 360" in err
    assert f"{f}: forecast.margn_m: unknown key (did you mean 'margin_m'?)" in err
    assert "Traceback" not in err


def test_usage_error_exit_code_is_2():
    result = subprocess.run([sys.executable, "-m", "geoloc_studio.cli.main", "check"], capture_output=True, text=True, check=False)
    assert result.returncode == 2
    assert "the following arguments are required: project" in result.stderr
