"""Hostile drive recordings: impossible fixes, zero intrinsics, not MCAP, truncated, names that are paths."""

from __future__ import annotations

import numpy as np
import pytest
from hostile_kit import PINHOLE_K, assert_refused, case, cases, needs_tle, run

pytestmark = needs_tle
T0_NS = 1_643_965_200_000_000_000  # 2022-02-04T09:00:00Z


def write_drive(path, n=12, latlon=None, K=None):
    import cv2

    from geoloc_studio.drives.write import DriveWriter

    K = PINHOLE_K if K is None else K
    img = np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    jpg = cv2.imencode(".jpg", img)[1].tobytes()
    with DriveWriter(path, "ros2") as w:
        for k in range(n):
            t = T0_NS + k * 100_000_000
            w.compressed_image(t, jpg)
            w.camera_info(t, K, 640, 480)
            lat, lon = latlon(k) if latlon else (51.5109 + k * 1e-6, -0.1295)
            w.navsat_fix(t, lat, lon, 40.0, 2, [4e-4, 0, 0, 0, 4e-4, 0, 0, 0, 1e-3])
    return path


@case("drives", 2)
def test_fix_at_latitude_95_is_ignored_and_later_commands_work(tmp_path, capsys, world):
    drive = write_drive(world.project / "d1.mcap", latlon=lambda k: (95.0, -0.1295) if k == 3 else (51.5109, -0.1295))
    text = assert_refused(run(capsys, "drive", "add", world.project, drive), 0, "/gnss/fix", "impossible values",
                          "latitude 95")
    assert "added drive 'd1'" in text
    # a second add and the coverage still work on this project
    drive2 = write_drive(world.project / "d2.mcap")
    assert_refused(run(capsys, "drive", "add", world.project, drive2), 0, "added drive 'd2'")
    assert_refused(run(capsys, "drive", "coverage", world.project), 0)
    world.assert_untouched(project_file_too=False)


@pytest.mark.parametrize(("K", "words"), cases("drives", [
    (np.zeros((3, 3)), "focal lengths fx = 0"),
    (np.array([[500.0, 0, 2000], [0, 500, 240], [0, 0, 1]]), "principal point"),
    (np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 0]]), "last row"),
    (np.array([[np.nan, 0, 320], [0, 500, 240], [0, 0, 1]]), "non-finite"),
]))
def test_impossible_camera_intrinsics(tmp_path, capsys, K, words):
    drive = write_drive(tmp_path / "cam.mcap", K=K)
    assert_refused(run(capsys, "drive", "info", drive), 1, "cam.mcap", "/camera/camera_info", words)


@pytest.mark.parametrize(("content", "words"), cases("drives", [
    (b"", "not an MCAP file"),
    (b"PK\x03\x04zipfile", "not an MCAP file"),
    (b"\x89MCAP0\r\n" + b"\x00" * 7, "truncated"),
]))
def test_not_a_drive(tmp_path, capsys, world, content, words):
    (world.project / "bad.mcap").write_bytes(content)
    text = assert_refused(run(capsys, "drive", "add", world.project, world.project / "bad.mcap"), 1, "bad.mcap")
    assert words in text or "not a drive recording" in text
    world.assert_untouched()


@case("drives")
def test_a_foreign_file_is_not_echoed(capsys, world):
    (world.project / "secret.mcap").write_bytes(b"s3cr3tKY" + b"password=hunter2\n" * 4)
    world.freeze()
    text = assert_refused(run(capsys, "drive", "info", world.project / "secret.mcap"), 1, "secret.mcap",
                          "not an MCAP file", "MCAP magic")
    assert "s3cr3t" not in text and "hunter2" not in text
    world.assert_untouched()


@case("drives")
def test_truncated_drive_says_truncated(tmp_path, capsys):
    drive = write_drive(tmp_path / "t.mcap", n=30)
    data = drive.read_bytes()
    drive.write_bytes(data[: len(data) * 2 // 3])
    assert_refused(run(capsys, "drive", "info", drive), 1, "t.mcap", "truncated at byte offset")


@pytest.mark.parametrize("name", cases("drives", ["../victim", "a/b", "x--y", ".hidden"]))
def test_drive_name_that_is_a_path(tmp_path, capsys, world, name):
    drive = write_drive(world.project / "ok.mcap")
    world.freeze()
    assert_refused(run(capsys, "drive", "add", world.project, drive, "--name", name), 1, "drive name", "letters, digits")
    world.assert_untouched()


@case("drives")
def test_file_name_becomes_a_valid_drive_name(tmp_path, capsys, world):
    drive = write_drive(world.project / "Mon 4 Feb..v2 (copy).mcap")
    assert_refused(run(capsys, "drive", "add", world.project, drive), 0, "added drive 'Mon-4-Feb-v2-copy'")


@case("drives")
def test_drive_outside_the_project_is_stored_absolute(tmp_path, capsys, world):
    drive = write_drive(tmp_path / "elsewhere.mcap")
    world.freeze(drive)
    assert_refused(run(capsys, "drive", "add", world.project, drive), 0)
    assert f'path = "{drive.resolve().as_posix()}"' in (world.project / "project.toml").read_text()
    assert_refused(run(capsys, "check", world.project), 0, "elsewhere.mcap: outside the project folder (stored absolute")
    world.assert_untouched(project_file_too=False)


@case("drives")
def test_truncated_mapping_drive_is_named_as_truncated(tmp_path):
    from geoloc_studio.errors import InputError
    from geoloc_studio.mapping.source import read_drive

    drive = write_drive(tmp_path / "m.mcap", n=30)
    data = drive.read_bytes()
    drive.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"m\.mcap: file truncated at byte offset .* frames and .* GNSS fixes were read"):
        read_drive(drive, "EPSG:27700")
