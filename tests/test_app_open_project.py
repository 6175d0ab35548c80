"""Opening projects (issue 15 item 5): the picker with completion, recent projects in the user's
config dir, "discard and open" with unsaved edits, the folder in the title."""

from __future__ import annotations

import json
import shutil

from app_fixtures import open_and_wait, wait_until
from geoloc_studio.app.screens.confirm import QuitScreen
from geoloc_studio.app.screens.new_project import NewProjectScreen
from geoloc_studio.app.screens.open_project import OpenProjectScreen, PathSuggester, project_file_of
from geoloc_studio.app.studio import GeolocApp
from geoloc_studio.app.user_config import UserConfig, config_dir

SIZE = (120, 40)


async def test_path_completion_completes_folders_only(tmp_path):
    (tmp_path / "canyon_east").mkdir()
    (tmp_path / "canyon_east" / "project.toml").write_text("")
    (tmp_path / "canyon.txt").write_text("")
    folders = PathSuggester()
    assert await folders.get_suggestion(str(tmp_path / "can")) == str(tmp_path / "canyon_east") + "/"
    assert await folders.get_suggestion(str(tmp_path / "nothing")) is None
    assert await PathSuggester(files=True).get_suggestion(str(tmp_path / "canyon.")) == str(tmp_path / "canyon.txt")
    assert project_file_of(str(tmp_path / "canyon_east")) == tmp_path / "canyon_east" / "project.toml"
    assert project_file_of(str(tmp_path)) is None


def test_user_config_round_trip_and_a_corrupt_file_is_ignored(user_config_home):
    assert config_dir() == user_config_home / "geoloc-studio"
    cfg, note = UserConfig.load()
    assert note is None and cfg.recent == []
    cfg.add_recent(user_config_home)
    cfg.theme = "textual-light"
    cfg.save()
    again, note = UserConfig.load()
    assert note is None and again.recent == [str(user_config_home.resolve())] and again.theme == "textual-light"
    cfg.path.write_text("{not json")
    broken, note = UserConfig.load()
    assert broken.recent == [] and note is not None and str(cfg.path) in note
    cfg.path.write_text(json.dumps({"recent": "oops", "theme": 3}))
    odd, note = UserConfig.load()
    assert odd.recent == [] and odd.theme is None and "recent" in note


async def test_a_corrupt_config_is_logged_and_the_app_still_opens(small_project, user_config_home):
    (user_config_home / "geoloc-studio").mkdir()
    (user_config_home / "geoloc-studio" / "studio.json").write_bytes(b"\xff\xfe garbage")
    app = GeolocApp(small_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        assert any("studio.json" in text and level == "warning" for level, text in app.log_pane.log_panel.entries)
    # Opening a project rewrote it (atomically) with the project as the one recent entry.
    assert json.loads((user_config_home / "geoloc-studio" / "studio.json").read_text())["recent"] == [
        str(small_project.resolve())]


async def test_ctrl_o_with_unsaved_edits_offers_discard_and_open_then_the_picker(forecast_project, tmp_path):
    other = tmp_path / "second_site"
    shutil.copytree(forecast_project, other, ignore=shutil.ignore_patterns("cache"))
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        assert forecast_project.name in app.sub_title  # the folder is in the title
        assert app.session.dirty  # the cached forecast's proposals are not saved
        await pilot.press("ctrl+o")
        assert isinstance(app.screen, QuitScreen)
        labels = [str(b.label) for b in app.screen.query("Button")]
        assert "Discard and open (d)" in labels and "Save and open (s)" in labels
        await pilot.press("d")
        await pilot.pause()
        picker = app.screen
        assert isinstance(picker, OpenProjectScreen)
        picker.path_input.value = str(tmp_path / "nowhere")
        await pilot.press("enter")
        assert isinstance(app.screen, OpenProjectScreen) and "no project.toml" in str(picker.error.render())
        picker.path_input.value = str(tmp_path / "sec")
        picker.path_input.cursor_position = len(picker.path_input.value)
        await pilot.press("o")
        await wait_until(pilot, lambda: picker.path_input._suggestion, 10, "the completion")  # found in a worker
        await pilot.press("right")  # accepts the completion
        assert picker.path_input.value == str(other) + "/"
        await pilot.press("enter")
        await wait_until(pilot, lambda: app.session.project is not None and app.session.project.root == other,
                         what="the second project")
        await wait_until(pilot, lambda: "second_site" in app.sub_title, what="the title")
        assert not app.session.dirty or app.session.history.current.label != "opened"
        # Both are recent now; the picker lists the other one.
        cfg, _ = UserConfig.load()
        assert cfg.recent[:2] == [str(other.resolve()), str(forecast_project.resolve())]
        await pilot.press("ctrl+o")
        await pilot.pause()
        if isinstance(app.screen, QuitScreen):
            await pilot.press("d")
            await pilot.pause()
        assert isinstance(app.screen, OpenProjectScreen)
        assert [str(p) for p in app.screen.recent] == [str(forecast_project.resolve())]
        await pilot.press("escape")


async def test_ctrl_n_also_asks_before_dropping_unsaved_edits(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("ctrl+n")
        assert isinstance(app.screen, QuitScreen)
        await pilot.press("escape")
        assert not isinstance(app.screen, (QuitScreen, NewProjectScreen)) and app.session.dirty
        await pilot.press("ctrl+n")
        await pilot.press("d")
        await pilot.pause()
        assert isinstance(app.screen, NewProjectScreen)


async def test_a_typed_path_with_brackets_is_named_not_read_as_markup(small_project, user_config_home, tmp_path):
    # "[/old]" in a folder name: the error line read it as a closing tag and the app crashed
    typed = str(tmp_path / "[/old]")
    app = GeolocApp(small_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("ctrl+o")
        await wait_until(pilot, lambda: isinstance(app.screen, OpenProjectScreen))
        app.screen.path_input.value = typed
        await pilot.press("enter")
        await pilot.pause()
        assert str(app.screen.error.render()) == f"no project.toml in {typed}: pick a project folder"
