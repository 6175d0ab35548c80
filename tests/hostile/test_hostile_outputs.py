"""Output paths and paths built from names: devices, FIFOs, folders, '-', symlinks, pack folders, read-only."""

from __future__ import annotations

import os
import stat
import threading

import pytest
from hostile_kit import GPS_TLE, X0, Y0, assert_refused, case, cases, needs_tle, run

pytestmark = needs_tle
SAT = ["satellites", str(GPS_TLE), "--lat", "51.5", "--lon", "-0.1", "--start", "2022-02-04T06:00:00Z",
       "--end", "2022-02-04T06:10:00Z", "--step-s", "600"]


def horizon_args(world, out):
    (world.project / "pts.csv").write_text(f"id,x,y\na,{X0 + 100},{Y0 + 200.5}\n")
    return ["horizon", world.project / "dsm.tif", world.project / "pts.csv", "--azimuth-step-deg", "10",
            "--max-distance-m", "60", "-o", out]


COMMANDS = ["satellites", "horizon", "forecast"]


def command(name, world, out):
    if name == "satellites":
        return [*SAT, "-o", out]
    if name == "horizon":
        return horizon_args(world, out)
    return ["forecast", world.project, "--samples-csv", out]


@pytest.mark.parametrize("name", cases("output paths", COMMANDS))
def test_dash_is_stdout(capsys, world, name):
    world.freeze()
    rc, out, err = run(capsys, *command(name, world, "-"))
    assert rc == 0, err
    assert out.splitlines()[0].split(",")[0] in ("time_utc", "id", "chainage_m")
    assert not (world.project / "-").exists() and not os.path.exists("-")
    world.assert_untouched(project_file_too=False)


@pytest.mark.parametrize("name", cases("output paths", COMMANDS))
def test_folder_as_output_is_a_clear_error(capsys, world, name):
    out = world.base / "outdir"
    out.mkdir()
    world.freeze()
    assert_refused(run(capsys, *command(name, world, out)), 1, "outdir", "is a folder")
    world.assert_untouched()  # refused before the work: the forecast did not save its segments either


@pytest.mark.parametrize("name", cases("output paths", COMMANDS))
def test_fifo_is_written_in_place(capsys, world, name):
    fifo = world.base / "pipe"
    os.mkfifo(fifo)
    got = []

    def read_fifo() -> None:
        with open(fifo, "rb") as f:
            got.append(f.read())

    reader = threading.Thread(target=read_fifo, daemon=True)  # never keeps pytest alive if the write fails
    reader.start()
    world.freeze(fifo)
    rc, _out, err = run(capsys, *command(name, world, fifo))
    reader.join(30)
    assert rc == 0, err
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and got and got[0].count(b"\n") >= 2
    world.assert_untouched(project_file_too=False)


@case("output paths")
def test_two_outputs_on_stdout_are_refused(capsys, world):
    assert_refused(run(capsys, "forecast", world.project, "--json", "--samples-csv", "-"), 2, "both write to stdout")
    world.assert_untouched()


@case("output paths")
def test_character_device_stays_a_device(capsys, world):
    # /dev/null is the one device every machine has and nobody minds being written to; as root the
    # old code replaced it with a regular file for the whole machine.
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    rc, _out, err = run(capsys, *command("satellites", world, "/dev/null"))
    assert rc == 0, err
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


@case("output paths")
def test_output_symlink_is_followed(capsys, world):
    target = world.base / "real.csv"
    target.write_text("old\n")
    link = world.base / "link.csv"
    link.symlink_to(target)
    world.freeze(target)
    assert run(capsys, *command("satellites", world, link))[0] == 0
    assert link.is_symlink() and target.read_text().startswith("time_utc")
    world.assert_untouched(project_file_too=False)


@case("output paths")
def test_symlinked_project_file_is_saved_through(capsys, world):
    real = world.base / "shared.toml"
    (world.project / "project.toml").rename(real)
    (world.project / "project.toml").symlink_to(real)
    world.freeze(real)
    assert run(capsys, "forecast", world.project)[0] == 0
    assert (world.project / "project.toml").is_symlink()
    assert "[[segments]]" in real.read_text()
    world.assert_untouched(project_file_too=False)


@case("output paths")
def test_output_in_a_missing_parent_below_a_file(capsys, world):
    (world.base / "afile").write_text("x")
    world.freeze()
    assert_refused(run(capsys, *command("satellites", world, world.base / "afile" / "out.csv")), 1, "afile")
    world.assert_untouched(project_file_too=False)


@case("output paths", 3)
def test_pack_and_work_paths_are_proved_inside(world):
    from geoloc_studio.errors import InputError
    from geoloc_studio.mapping.jobs import pack_path_for, workspace_for
    from geoloc_studio.mapping.relocalise import run_path
    from geoloc_studio.project import Project

    project = Project.load(world.project)
    for bad in ("../../victim", "/tmp/x", ".."):
        with pytest.raises(InputError, match="segment id"):
            pack_path_for(project, bad)
        with pytest.raises(InputError):
            workspace_for(project, "seg-001", bad)
        with pytest.raises(InputError):
            run_path(project, bad, "qa")
    # a maps/ folder that is a symlink out of the project is refused too
    (world.project / "maps").symlink_to(world.victim)
    with pytest.raises(InputError, match="leads outside"):
        pack_path_for(project, "seg-001")
    world.assert_untouched()


@case("output paths", 2)
def test_pack_write_never_replaces_what_is_not_a_pack(world):
    from geoloc_studio.mapping.mappack import MapPackError, _replaceable_pack

    users = world.project / "maps" / "seg-001"
    users.mkdir(parents=True)
    (users / "notes.txt").write_text("mine")
    with pytest.raises(MapPackError, match="not a geoloc-studio map pack"):
        _replaceable_pack(users)
    link = world.project / "maps" / "seg-002"
    link.symlink_to(world.victim)
    with pytest.raises(MapPackError, match="not a map pack folder"):
        _replaceable_pack(link)
    assert (users / "notes.txt").read_text() == "mine"
    world.assert_untouched()


@case("output paths")
def test_save_into_an_unwritable_place_is_a_clear_error(capsys, world):
    # root ignores permission bits, so the project folder is made unwritable another way: its lock file
    # and temp files would have to go below a regular file
    from geoloc_studio.errors import GeolocError
    from geoloc_studio.fsutil import atomic_write_text, file_lock

    blocker = world.base / "blocker"
    blocker.write_text("")
    with pytest.raises(GeolocError, match="blocker"):
        atomic_write_text(blocker / "x.toml", "x")
    with pytest.raises(GeolocError, match="blocker"), file_lock(blocker / ".lock"):
        pass


@case("output paths")
def test_map_pack_manifest_path_in_the_project_file_is_a_name(capsys, world):
    text = (world.project / "project.toml").read_text() + (
        '\n[[map_builds]]\nsegment_id = "seg-001"\ndrive = "mapping"\nmap_pack = "../../victim"\n')
    (world.project / "project.toml").write_text(text)
    world.freeze()
    assert_refused(run(capsys, "check", world.project), 1, "map_builds[0].map_pack", "maps/<segment id>")
    world.assert_untouched()
