"""The app and another program saving the same project: followed when nothing is unsaved, offered
(merge on ctrl+s, ctrl+r reload) when there are unsaved edits; never a lost drive."""

from __future__ import annotations

from hostile_kit import case, needs_tle

pytestmark = needs_tle
SIZE = (160, 50)


def _add_drive_elsewhere(root, name: str) -> None:
    from geoloc_studio.project import DriveInput, Project

    p = Project.load(root)
    p.model.inputs.drives = [*p.model.inputs.drives, DriveInput(name=name, path=f"{name}.mcap")]
    p.save()


@case("concurrent use", 2)
async def test_app_follows_and_merges_a_cli_save(world):
    from app_fixtures import open_and_wait, wait_until
    from geoloc_studio.app.studio import GeolocApp
    from geoloc_studio.project import Project, Segment

    app = GeolocApp(world.project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        s = app.session
        # nothing unsaved here: the CLI's drive is taken in at the next look
        _add_drive_elsewhere(world.project, "cli1")
        app.watch_project_file()
        assert [d.name for d in s.project.model.inputs.drives] == ["cli1"]
        # unsaved edits here, a drive added meanwhile: a warning, and ctrl+s keeps both
        s.edit("hand edit", [Segment(id="seg-001", start_m=80.0, end_m=140.0, mode="visual", source="manual")])
        _add_drive_elsewhere(world.project, "cli2")
        app.watch_project_file()
        assert any("changed on disk" in m and "ctrl+s merges" in m for m in _log(app))
        await pilot.press("ctrl+s")
        await wait_until(pilot, lambda: not s.dirty, 10, "the save")
        saved = Project.load(world.project).model
        assert [d.name for d in saved.inputs.drives] == ["cli1", "cli2"]
        assert [x.id for x in saved.segments] == ["seg-001"]
        # ctrl+r reloads, dropping an unsaved edit
        s.edit("another", [])
        await pilot.press("ctrl+r")
        await pilot.pause()
        assert not s.dirty and [x.id for x in s.segments] == ["seg-001"]


def _log(app) -> list[str]:
    return [text for _level, text in app.log_pane.log_panel.entries]
