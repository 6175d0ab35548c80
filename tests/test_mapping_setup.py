"""What a user sets up for visual maps: `new` writes a commented [mapping] section and takes the
antenna height; `check` warns without a DTM and measures each drive's geoid offset against it."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import rasterio
import tomlkit
from rasterio.transform import from_origin

from geoloc_studio.cli.main import main
from geoloc_studio.project import Project
from test_cli_project import TLE

X0, Y0 = 530000.0, 180000.0


def _raster(path, value_m: float, size_m: int = 400) -> None:
    with rasterio.open(path, "w", driver="GTiff", width=size_m, height=size_m, count=1, dtype="float32",
                       crs="EPSG:27700", transform=from_origin(X0, Y0 + size_m, 1.0, 1.0), nodata=-9999.0) as ds:
        ds.write(np.full((size_m, size_m), value_m, "float32"), 1)


@pytest.fixture
def inputs(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    _raster(data / "dsm.tif", 12.0)
    _raster(data / "dtm.tif", 12.0)
    (data / "route.csv").write_text(f"x,y\n{X0 + 100},{Y0 + 200}\n{X0 + 300},{Y0 + 200}\n")
    for f in TLE:
        shutil.copy(f, data / f.name)
    return data


def _new(tmp_path, inputs, *extra) -> int:
    args = ["new", str(tmp_path / "proj"), "--route", str(inputs / "route.csv"), "--dsm", str(inputs / "dsm.tif")]
    for f in sorted(inputs.glob("*.txt")):
        args += ["--tle", str(f)]
    return main(args + list(extra))


def test_new_writes_every_mapping_setting_with_its_comment(tmp_path, inputs):
    assert _new(tmp_path, inputs, "--antenna-height-m", "1.8") == 0
    text = (tmp_path / "proj" / "project.toml").read_text()
    doc = tomlkit.parse(text)
    from geoloc_studio.project.model import MappingSettings

    assert set(doc["mapping"]) == set(MappingSettings.model_fields)
    for key in MappingSettings.model_fields:
        line = next(ln for ln in text.splitlines() if ln.startswith(f"{key} ="))
        assert "#" in line, line  # each setting says what it is
    project = Project.load(tmp_path / "proj")
    assert project.model.forecast.antenna_height_m == 1.8
    assert project.model.mapping.gnss_time_offset_s == 0.0


def _drive(path, alt_of_ground_m: float) -> None:
    """RTK fixes along the route whose altitude is ground (12 m) + antenna 1.5 m + ``alt_of_ground_m``."""
    from pyproj import Transformer

    from drives_fixtures import T0_NS, jpeg
    from geoloc_studio.drives.write import DriveWriter

    to_ll = Transformer.from_crs("EPSG:27700", "EPSG:4326", always_xy=True).transform
    rng = np.random.default_rng(0)
    with DriveWriter(path, "ros2") as w:
        for k in range(60):
            lon, lat = to_ll(X0 + 120 + 2 * k, Y0 + 198.4)
            alt = 12.0 + 1.5 + alt_of_ground_m + rng.normal(scale=0.03)
            w.navsat_fix(T0_NS + k * 100_000_000, lat, lon, alt, 2, [4e-4, 0, 0, 0, 4e-4, 0, 0, 0, 9e-4])
            w.compressed_image(T0_NS + k * 100_000_000, jpeg(k, 16, 12))


def test_check_estimates_the_geoid_offset_of_each_drive_against_the_dtm(tmp_path, inputs, capsys):
    assert _new(tmp_path, inputs, "--dtm", str(inputs / "dtm.tif")) == 0
    root = tmp_path / "proj"
    _drive(root / "ellipsoidal.mcap", 45.9)
    _drive(root / "orthometric.mcap", 0.0)
    assert main(["drive", "add", str(root), str(root / "ellipsoidal.mcap")]) == 0
    assert main(["drive", "add", str(root), str(root / "orthometric.mcap")]) == 0
    capsys.readouterr()
    main(["check", str(root)])
    out = capsys.readouterr().out
    ell = next(ln for ln in out.splitlines() if "ellipsoidal: GNSS altitudes" in ln)
    orth = next(ln for ln in out.splitlines() if "orthometric: GNSS altitudes" in ln)
    assert ell.lstrip().startswith("WARN mapping") and "stand 45.90 m" in ell and "look ellipsoidal" in ell
    assert "fix: set [mapping] geoid_height_m = 45.9 in project.toml" in out
    assert orth.lstrip().startswith("ok") and "look orthometric already" in orth  # the project's 0 fits it


def test_check_warns_that_without_a_dtm_maps_are_weaker(tmp_path, inputs, capsys):
    assert _new(tmp_path, inputs) == 0
    root = tmp_path / "proj"
    _drive(root / "d.mcap", 45.9)
    assert main(["drive", "add", str(root), str(root / "d.mcap")]) == 0
    capsys.readouterr()
    main(["check", str(root)])
    out = capsys.readouterr().out
    assert "WARN mapping   no DTM: map builds get no ground or DSM-wall terms" in out
    assert "fix: add a bare-ground DTM as inputs.dtm" in out
