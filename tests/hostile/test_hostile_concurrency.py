"""Concurrent use: two programs saving the same project keep each other's changes, or refuse clearly."""

from __future__ import annotations

import multiprocessing as mp

import pytest
from hostile_kit import assert_refused, case, needs_tle, run

pytestmark = needs_tle


def _add_drives(root: str, prefix: str, n: int) -> None:
    from geoloc_studio.project import DriveInput, Project

    for k in range(n):
        p = Project.load(root)
        p.model.inputs.drives = [*p.model.inputs.drives, DriveInput(name=f"{prefix}{k}", path=f"{prefix}{k}.mcap")]
        p.save()


@case("concurrent use")
def test_forecast_keeps_a_drive_added_while_it_ran(capsys, world):
    """The finding: a forecast that loaded the project before `drive add` saved dropped that drive."""
    from geoloc_studio.forecast import run_forecast
    from geoloc_studio.forecast.segments import update_auto_segments
    from geoloc_studio.project import DriveInput, Project

    forecasting = Project.load(world.project)
    other = Project.load(world.project)
    other.model.inputs.drives = [DriveInput(name="added", path="added.mcap")]
    other.save()
    result = run_forecast(forecasting, use_cache=False)
    forecasting.model.segments, _ = update_auto_segments(forecasting.model.segments, result.segments)
    taken = forecasting.save()
    saved = Project.load(world.project).model
    assert [d.name for d in saved.inputs.drives] == ["added"] and saved.segments
    assert any(t.startswith("inputs") for t in taken)
    world.assert_untouched(project_file_too=False)


@case("concurrent use")
def test_same_value_changed_on_both_sides_is_refused(world):
    from geoloc_studio.project import Project, ProjectError

    a, b = Project.load(world.project), Project.load(world.project)
    a.model.forecast.step_s = 300
    a.save()
    b.model.forecast.step_s = 120
    with pytest.raises(ProjectError, match=r"forecast\.step_s: changed here and, meanwhile, on disk"):
        b.save()
    assert Project.load(world.project).model.forecast.step_s == 300


@case("concurrent use")
def test_both_sides_edit_different_keys_merge(world):
    from geoloc_studio.project import Project

    a, b = Project.load(world.project), Project.load(world.project)
    a.model.forecast.step_s = 300
    a.save()
    b.model.description = "checked"
    b.save()
    m = Project.load(world.project).model
    assert m.forecast.step_s == 300 and m.description == "checked"


@case("concurrent use")
def test_deleted_on_one_side_changed_on_the_other_is_refused(world):
    from geoloc_studio.project import DriveInput, Project, ProjectError

    p = Project.load(world.project)
    p.model.inputs.drives = [DriveInput(name="d", path="d.mcap")]
    p.save()
    a, b = Project.load(world.project), Project.load(world.project)
    a.model.inputs.drives = []
    a.save()
    b.model.inputs.drives = [DriveInput(name="d", path="other.mcap")]
    with pytest.raises(ProjectError, match=r"inputs\.drives\[d\]"):
        b.save()


@case("concurrent use")
def test_two_processes_adding_drives_lose_none(world):
    ctx = mp.get_context("fork")
    procs = [ctx.Process(target=_add_drives, args=(str(world.project), prefix, 8)) for prefix in ("a", "b")]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
        assert p.exitcode == 0
    from geoloc_studio.project import Project

    names = sorted(d.name for d in Project.load(world.project).model.inputs.drives)
    assert names == sorted([f"a{k}" for k in range(8)] + [f"b{k}" for k in range(8)])


@case("concurrent use")
def test_changed_on_disk_and_reload(world):
    from geoloc_studio.project import Project

    a, b = Project.load(world.project), Project.load(world.project)
    assert not a.changed_on_disk()
    b.model.description = "from b"
    b.save()
    assert a.changed_on_disk()
    a.model.name = "renamed"
    assert a.merge_from_disk() == ["description"]
    assert a.model.description == "from b" and a.model.name == "renamed" and not a.changed_on_disk()
    a.reload()
    assert a.model.name == "tiny"


@case("concurrent use")
def test_cli_conflict_message_names_the_key(capsys, world):
    from geoloc_studio.project import Project

    stale = Project.load(world.project)
    stale.model.forecast.margin_m = 12.0
    rc, _out, err = run(capsys, "forecast", world.project)  # writes segments
    assert rc == 0, err
    edited = Project.load(world.project)
    edited.model.forecast.margin_m = 15.0
    edited.save()
    from geoloc_studio.project import ProjectError

    with pytest.raises(ProjectError) as exc:
        stale.save()
    assert "project.toml: forecast.margin_m: changed here and, meanwhile, on disk" in str(exc.value)
    assert_refused((1, "", str(exc.value)), 1, "project.toml", "forecast.margin_m")
