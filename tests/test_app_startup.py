"""Start-up (issue 15 item 8): the main screen, its Overview showing the project's name and inputs,
before numpy, pydantic and the forecast load; the project read in the open worker and shown in the
same screen; a bad project still ends `geoloc-studio open`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from geoloc_studio.app.peek import peek_project

ROOT = Path(__file__).resolve().parent.parent

# A fresh interpreter: the test process has numpy and pydantic loaded already.
CHILD = r"""
import json, sys
from pathlib import Path
import geoloc_studio.app.studio as studio
from geoloc_studio.app.studio import GeolocApp
HEAVY = ("numpy", "pydantic", "geoloc_studio.project", "geoloc_studio.forecast", "geoloc_studio.app.drawing",
         # the hidden tabs' panes: imported when their tab is first shown
         "geoloc_studio.app.panes.route", "geoloc_studio.app.panes.sky", "geoloc_studio.app.panes.drives",
         "geoloc_studio.app.panes.log", "geoloc_studio.app.panes.time")
seen = {}

class Watched(GeolocApp):
    CSS_PATH = str(Path(studio.__file__).parent / GeolocApp.CSS_PATH)

    def _first_painted(self):
        seen["heavy_at_first_paint"] = sorted(m for m in HEAVY if m in sys.modules)
        seen["first_screen"] = self.export_screenshot()
        seen["first_screen_is_main"] = self.screen is self.main
        super()._first_painted()

    async def _full_screen_drawn(self):
        preview = self.overview.settings_form.preview
        seen["settings_text"] = " ".join(s.text for y in range(preview.size.height) for s in preview.render_line(y))
        seen["fields_before"] = self.overview.settings_form.fields_built
        seen["pyproj_at_full_screen"] = "pyproj" in sys.modules
        seen["numpy_at_full_screen"] = "numpy" in sys.modules
        seen["summary_at_full_screen"] = str(self.session.summary_rows())
        seen["full_screen"] = self.export_screenshot()
        seen["keys_at_full_screen"] = self.check_action("save", ())
        await super()._full_screen_drawn()

    def _fields_drawn(self):
        seen["fields_after"] = self.overview.settings_form.fields_built
        seen["same_screen"] = self.screen is self.main
        seen["crs_checked"] = self.session.project.crs_checked
        seen["summary_when_ready"] = str(self.session.summary_rows())
        seen["arrays_when_ready"] = self.session.forecast is not None and self.session.n_samples
        seen["keys_when_ready"] = self.check_action("save", ())
        seen["ready_screen"] = self.export_screenshot()
        self.exit()

app = Watched(sys.argv[1])
app.run(headless=True, size=(120, 40))
seen["events"] = [app.first_paint.is_set(), app.screen_drawn.is_set()]
print(json.dumps(seen))
"""


def test_the_first_screen_shows_the_project_before_the_heavy_modules_load(forecast_project, tmp_path):
    env = {"XDG_CONFIG_HOME": str(tmp_path), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    child = tmp_path / "child.py"  # a file: Textual reads an App subclass's source
    child.write_text(CHILD)
    out = subprocess.run([sys.executable, str(child), str(forecast_project)], capture_output=True, text=True,
                         timeout=300, cwd=ROOT, check=True, env=env)
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    # Nothing of numpy, pydantic, the project model, the forecast or the hidden tabs' panes was
    # loaded for the first frame ...
    assert seen["heavy_at_first_paint"] == []
    # ... which is the main screen, its Overview already saying what the project is (read from
    # project.toml with tomllib); the project then fills in the same screen (no second one).
    assert seen["first_screen_is_main"] and seen["same_screen"]
    shot = seen["first_screen"].replace("&#160;", " ")
    for words in ("Overview", "urban_canyon", "EPSG:27700", "route.geojson", "2022-02-04 06:00", "loading the project"):
        assert words in shot, words
    # The full screen shows the settings as text first; their input fields follow a frame later.
    assert "antenna_height_m" in seen["settings_text"] and "1.5" in seen["settings_text"]
    assert seen["fields_before"] is False and seen["fields_after"] is True
    assert seen["events"] == [True, True]
    # PROJ's check of the CRS comes after the full screen (pyproj is not even imported for it):
    # meanwhile the CRS says so and only quitting acts; then the keys come alive.
    assert seen["pyproj_at_full_screen"] is False
    assert "EPSG:27700  (checking with PROJ ...)" in seen["full_screen"].replace("&#160;", " ")
    assert seen["keys_at_full_screen"] is None
    assert seen["crs_checked"] is True and seen["keys_when_ready"] is True
    ready = seen["ready_screen"].replace("&#160;", " ")
    assert "EPSG:27700" in ready and "checking with PROJ" not in ready
    # Nor numpy: the Overview's forecast numbers come from the glance beside the cache, and are
    # those the arrays give once they have loaded, right after.
    assert seen["numpy_at_full_screen"] is False
    assert "samples x 13 epochs" in seen["summary_at_full_screen"]
    assert "samples x 13 epochs" in seen["full_screen"].replace("&#160;", " ")
    assert seen["summary_at_full_screen"] == seen["summary_when_ready"]
    assert seen["arrays_when_ready"] > 0


def _cache_made_for(project_folder: Path, crs: str) -> None:
    """The project with ``crs``, its cached forecast keyed to it: as when the cache was made while
    PROJ still knew that CRS (another PROJ database or version since), the only way a CRS the
    open worker no longer checks can fail after the full screen."""
    from geoloc_studio.forecast.pipeline import CACHE_FILE, inputs_hash
    from geoloc_studio.forecast.result import ForecastResult
    from geoloc_studio.project import Project

    toml = project_folder / "project.toml"
    toml.write_text(toml.read_text().replace('crs = "EPSG:27700"', f'crs = "{crs}"'))
    cache = project_folder / "cache" / CACHE_FILE
    result = ForecastResult.load(cache)
    result.inputs_hash = inputs_hash(Project.load(project_folder, crs_later=True))
    result.save(cache)


def _open_headless(monkeypatch, tmp_path) -> list[bool]:
    """``geoloc-studio open`` runs the app headless; the list gets, per run, whether it drew the screen."""
    from geoloc_studio.app.studio import GeolocApp

    drawn = []
    run = GeolocApp.run

    def headless(self, **kw):
        try:
            return run(self, headless=True, size=(120, 40))
        finally:
            drawn.append(self.screen_drawn.is_set())

    monkeypatch.setattr(GeolocApp, "run", headless)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    return drawn


def test_a_crs_that_fails_after_the_full_screen_still_ends_open_with_its_error(forecast_project, tmp_path,
                                                                              monkeypatch, capsys):
    from geoloc_studio.cli.main import main

    drawn = _open_headless(monkeypatch, tmp_path)
    _cache_made_for(forecast_project, "EPSG:4326")
    assert main(["open", str(forecast_project)]) == 1
    err = capsys.readouterr().err
    # The project was drawn (everything but its CRS checked) and then refused with the load's words.
    assert drawn == [True]
    assert "crs = 'EPSG:4326': must be a projected CRS in metres" in err
    assert not (tmp_path / "config" / "geoloc-studio" / "studio.json").exists()  # not a recent project


async def test_a_crs_that_fails_after_the_full_screen_leaves_no_project_in_the_app(forecast_project):
    from app_fixtures import wait_until
    from geoloc_studio.app.studio import GeolocApp

    _cache_made_for(forecast_project, "EPSG:99999999")
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(160, 50)) as pilot:
        await wait_until(pilot, lambda: app.startup_error is not None and not app._starting, what="the CRS check")
        await pilot.pause()
        assert app.screen_drawn.is_set() and not app.ready.is_set()
        assert app.session.project is None and app.sub_title == "no project"
        shown = "\n".join(app.overview.inputs.render_line(y).text for y in range(app.overview.inputs.size.height))
        assert "is not a CRS that PROJ knows" in shown
        assert "antenna_height_m" not in app.overview.settings_form.preview.render_line(0).text


def test_a_crs_the_route_needs_is_checked_before_the_screen_as_before(forecast_project, tmp_path, monkeypatch,
                                                                      capsys):
    # Without a cached forecast for it, the open reads the route, which needs PROJ anyway: the CRS
    # is checked there and the open fails before the full screen.
    from geoloc_studio.cli.main import main

    drawn = _open_headless(monkeypatch, tmp_path)
    toml = forecast_project / "project.toml"
    toml.write_text(toml.read_text().replace('crs = "EPSG:27700"', 'crs = "EPSG:4326"'))
    assert main(["open", str(forecast_project)]) == 1
    assert drawn == [False]
    assert "crs = 'EPSG:4326': must be a projected CRS in metres" in capsys.readouterr().err


def test_peek_reads_what_it_can_and_gives_up_quietly(tmp_path):
    assert peek_project(tmp_path / "missing") is None
    (tmp_path / "project.toml").write_text("name = 'x'\n[inputs\n")
    assert peek_project(tmp_path) is None  # not TOML: the real load says why
    (tmp_path / "project.toml").write_text(
        "name = 3\n[inputs]\nroute = 'r.geojson'\ndtm = 'g.tif'\ndrives = [{name = 'a'}, {name = 'b'}, 7]\n")
    peek = peek_project(tmp_path / "project.toml")
    # The first screen names what the Overview then lists: the DTM and each drive by name.
    assert (peek.name, peek.route, peek.dtm, peek.drives, peek.window) == ("3", "r.geojson", "g.tif", "a, b", "")


def test_open_with_a_bad_project_exits_1_and_says_why(tmp_path, monkeypatch, capsys):
    from geoloc_studio.app.studio import GeolocApp
    from geoloc_studio.cli.main import main

    run = GeolocApp.run
    monkeypatch.setattr(GeolocApp, "run", lambda self, **kw: run(self, headless=True, size=(80, 24)))
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    folder = tmp_path / "bad"
    folder.mkdir()
    (folder / "project.toml").write_text("schema_version = 1\nname = 'x'\ncrs = 'EPSG:4326'\n")
    assert main(["open", str(folder)]) == 1
    err = capsys.readouterr().err
    assert "project.toml" in err and "crs" in err


def test_open_pauses_the_cycle_collector_until_the_app_has_started(forecast_project, tmp_path, monkeypatch):
    # Python's collector traversed start-up's long-lived objects again and again before the full
    # screen (session 10: 60-75 ms of CPU): `geoloc-studio open` runs without it until the settings
    # are editable, then freezes what start-up made and runs it again; an open that fails too.
    import gc

    from geoloc_studio.app.studio import GeolocApp
    from geoloc_studio.cli.main import main

    seen = {}
    run, first_painted, fields_drawn = GeolocApp.run, GeolocApp._first_painted, GeolocApp._fields_drawn

    def at_first_paint(self):
        seen["first paint"] = gc.isenabled()
        first_painted(self)

    def at_ready(self):
        seen["ready"] = gc.isenabled()
        pane = fields_drawn(self)
        seen["started"] = (gc.isenabled(), gc.get_freeze_count() > 0)
        self.exit()
        return pane

    monkeypatch.setattr(GeolocApp, "_first_painted", at_first_paint)
    monkeypatch.setattr(GeolocApp, "_fields_drawn", at_ready)
    monkeypatch.setattr(GeolocApp, "run", lambda self, **kw: run(self, headless=True, size=(120, 40)))
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    try:
        assert main(["open", str(forecast_project)]) == 0
    finally:
        gc.unfreeze()  # (the test process's objects back into the collections)
    assert seen == {"first paint": False, "ready": False, "started": (True, True)}
    assert gc.isenabled()
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "project.toml").write_text("schema_version = 1\nname = 'x'\ncrs = 'EPSG:4326'\n")
    assert main(["open", str(bad)]) == 1
    assert gc.isenabled() and gc.get_freeze_count() == 0


async def test_the_footer_is_one_widget_greyed_in_the_first_frame_then_alive_in_place(forecast_project, monkeypatch):
    from app_fixtures import open_and_wait, wait_until
    from geoloc_studio.app.screens.main import StudioFooter
    from geoloc_studio.app.studio import GeolocApp

    drawn = []
    render = StudioFooter.render

    def recorded(self):
        drawn.append({k.action: k.enabled for k, _, _ in self.placed()})
        return render(self)

    monkeypatch.setattr(StudioFooter, "render", recorded)
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(160, 50)) as pilot:
        await open_and_wait(pilot, checks=False)
        # The footer redraws with its keys alive some frames after the project is ready.
        await wait_until(pilot, lambda: bool(drawn) and drawn[-1].get("save", False), what="the keys alive")
        footer = app.screen.query_one(StudioFooter)
        # One widget, not one per key (each styled, laid out and drawn in the first frame).
        assert not footer.children
        # Its first drawing has the tab's keys, greyed while the project loads; they then come alive
        # in the same places (no key added or moved).
        first, last = drawn[0], drawn[-1]
        assert {"save", "quit", "help", "command_palette"} <= set(first)
        assert not first["save"] and last["save"] and list(first) == list(last)



async def test_a_first_start_draws_its_full_screen_at_the_width_it_keeps(forecast_project, monkeypatch):
    # A first start (no kept screen) drew its full screen without the Overview's scrollbars; they
    # appeared a frame later, once Textual saw the panels overflow, and narrowed them: the panels
    # re-wrapped, so the "full screen" was not the screen the user then sees (a second layout).
    from app_fixtures import open_and_wait
    from geoloc_studio import screen_glance
    from geoloc_studio.app.studio import GeolocApp

    assert screen_glance.load_screen(forecast_project) is None  # a first start
    seen = {}

    def shape(app) -> tuple:
        left = app.overview.query_one("#overview-left")
        panels = (app.overview.inputs, app.overview.forecast_panel, app.overview.settings_form)
        return left.scrollbars_enabled, tuple(w.content_region.width for w in panels)

    full_screen_drawn, fields_drawn = GeolocApp._full_screen_drawn, GeolocApp._fields_drawn

    async def at_full_screen(self):
        seen["full screen"] = shape(self)
        await full_screen_drawn(self)

    def at_ready(self):
        seen["ready"] = shape(self)
        fields_drawn(self)

    monkeypatch.setattr(GeolocApp, "_full_screen_drawn", at_full_screen)
    monkeypatch.setattr(GeolocApp, "_fields_drawn", at_ready)
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(120, 40)) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.pause()
        seen["settled"] = shape(app)
    assert seen["ready"][0][0], "the left panel overflows here: its scrollbar is up"
    assert seen["full screen"] == seen["ready"] == seen["settled"]


async def test_the_overview_shows_paths_as_written_even_with_brackets_or_escapes(tmp_path):
    from textual.app import App

    from geoloc_studio.app.widgets.inputs_panel import InputsPanel

    # What the first frame shows comes from the file before validation: a closing-tag-like path
    # raised Rich's MarkupError, a layer in brackets vanished, an escape sequence reached the terminal
    (tmp_path / "project.toml").write_text(
        'name = "x\\u001b[2Jy"\ncrs = "EPSG:27700"\n'
        '[inputs]\nroute = { path = "data/[/old]/r.geojson" }\ndsm = ["[b]dsm.tif"]\n')
    peek = peek_project(tmp_path)

    class One(App):
        def compose(self):
            yield InputsPanel(id="inputs")

    app = One()
    async with app.run_test(size=(100, 20)) as pilot:
        panel = app.query_one(InputsPanel)
        panel.show_peek(peek, tmp_path)
        await pilot.pause()
        shown = "\n".join(panel.render_line(y).text for y in range(panel.size.height))
    assert "data/[/old]/r.geojson" in shown and "[b]dsm.tif" in shown
    assert "\x1b" not in shown and "x[2Jy" in shown


# A second start: the screen kept from the first (geoloc_studio/screen_glance.py), drawn before pydantic loads.
CHILD_KEPT = r"""
import json, sys
from pathlib import Path
import geoloc_studio.app.studio as studio
from geoloc_studio.app.studio import GeolocApp
seen = {}

class Watched(GeolocApp):
    CSS_PATH = str(Path(studio.__file__).parent / GeolocApp.CSS_PATH)

    def _first_painted(self):
        if self._glance_shown:  # (the first frame is the kept screen)
            seen["model_at_full_screen"] = sorted(m for m in ("pydantic", "numpy", "geoloc_studio.project")
                                                  if m in sys.modules)
            seen["full_screen"] = self.export_screenshot()
            seen["keys_at_full_screen"] = self.check_action("save", ())
        super()._first_painted()
        seen["full_screen_set"] = self.screen_drawn.is_set()

    async def _full_screen_drawn(self):
        seen["validated_screen"] = self.export_screenshot()
        await super()._full_screen_drawn()

    def open_failed(self, text, cancelled):
        seen["failed"] = text
        super().open_failed(text, cancelled)

    def _open_failed(self):
        super()._open_failed()
        self.call_after_refresh(self._failed_drawn)

    def _failed_drawn(self):
        seen["failed_screen"] = self.export_screenshot()
        self.exit()

    def _fields_drawn(self):
        super()._fields_drawn()
        seen["keys_when_ready"] = self.check_action("save", ())
        self.exit()

app = Watched(sys.argv[1])
app.run(headless=True, size=(120, 40))
print(json.dumps(seen))
"""


def _first_start(project: Path, tmp_path: Path) -> None:
    """Open ``project`` once, as a first start does (it keeps the start screen for the next)."""
    assert "full_screen" not in _second_start(project, tmp_path)


def _second_start(project: Path, tmp_path: Path) -> dict:
    child = tmp_path / "child_kept.py"  # a file: Textual reads an App subclass's source
    child.write_text(CHILD_KEPT)
    env = {"XDG_CONFIG_HOME": str(tmp_path), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    out = subprocess.run([sys.executable, str(child), str(project)], capture_output=True, text=True,
                         timeout=300, cwd=ROOT, check=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _text(svg: str) -> str:
    return svg.replace("&#160;", " ")


def test_a_second_start_draws_the_full_screen_before_the_project_model_loads(forecast_project, tmp_path):
    _first_start(forecast_project, tmp_path)
    seen = _second_start(forecast_project, tmp_path)
    # The first frame is the whole screen, drawn before pydantic, the project model or numpy are imported ...
    assert seen["model_at_full_screen"] == [] and seen["full_screen_set"] is True
    full = _text(seen["full_screen"])
    for words in ("samples x 13 epochs", "antenna_height_m", "EPSG:27700  (checking with PROJ ...)", "checking inputs"):
        assert words in full, words
    # ... with only quitting acting until the project has loaded and its CRS passed ...
    assert seen["keys_at_full_screen"] is None and seen["keys_when_ready"] is True
    # ... and it is the very screen that the validated project then draws.
    assert seen["full_screen"] == seen["validated_screen"]


def test_a_kept_screen_is_not_drawn_once_anything_it_came_from_changed(forecast_project, tmp_path):
    import os

    _first_start(forecast_project, tmp_path)
    toml = forecast_project / "project.toml"
    toml.write_text(toml.read_text().replace('name = "urban_canyon"', 'name = "renamed canyon"'))
    seen = _second_start(forecast_project, tmp_path)
    assert "full_screen" not in seen  # the project file changed: drawn from the model, as a first start
    assert "renamed canyon" in _text(seen["validated_screen"])
    # That start kept the new screen; then an input file is rewritten (a new DSM): not drawn either.
    assert "full_screen" in _second_start(forecast_project, tmp_path)
    dsm = forecast_project / "dsm.tif"
    os.utime(dsm, ns=(dsm.stat().st_atime_ns, dsm.stat().st_mtime_ns + 10**9))
    assert "full_screen" not in _second_start(forecast_project, tmp_path)
    # A start whose open reports an error (the forecast's arrays damaged behind its glance) keeps
    # no screen: the next start is drawn from the model again.
    (forecast_project / "cache" / "forecast.npz").write_bytes(b"not an npz")
    _second_start(forecast_project, tmp_path)
    assert "full_screen" not in _second_start(forecast_project, tmp_path)


def test_a_kept_screen_of_the_wrong_shape_is_not_drawn(forecast_project, tmp_path):
    # Its key still fits (only the screen's content is damaged): drawing it failed half-way through
    # the first frame with a TypeError; now the start draws from the model, as a first start.
    from geoloc_studio import screen_glance

    _first_start(forecast_project, tmp_path)
    path = screen_glance.glance_path(forecast_project)
    kept = json.loads(path.read_text())
    assert screen_glance.load_screen(forecast_project) == kept["screen"]
    for damage in ({"status": ["x"]}, {"overview": {**kept["screen"]["overview"], "head": 5}},
                   {"overview": {**kept["screen"]["overview"], "summary": [["route length", 3103]]}}):
        path.write_text(json.dumps({**kept, "screen": {**kept["screen"], **damage}}))
        assert screen_glance.load_screen(forecast_project) is None, damage
    seen = _second_start(forecast_project, tmp_path)
    assert "full_screen" not in seen and "failed" not in seen
    assert "samples x 13 epochs" in _text(seen["validated_screen"])


def test_a_kept_screen_never_stands_for_a_project_that_does_not_open(forecast_project, tmp_path, monkeypatch,
                                                                          capsys):
    # A screen kept for a project file that does not validate (as after an update of the app's
    # rules): the load's error replaces it, in the app and from the CLI.
    from geoloc_studio import screen_glance
    from geoloc_studio.app.loader import glance_path
    from geoloc_studio.cli.main import main
    from geoloc_studio.project import Project

    _first_start(forecast_project, tmp_path)
    project = Project.load(forecast_project)
    kept = json.loads(screen_glance.glance_path(forecast_project).read_text())["screen"]
    toml = forecast_project / "project.toml"
    toml.write_text(toml.read_text().replace("antenna_height_m = 1.5", "antenna_height_m = -4"))
    # Keyed to the invalid file's text (the key is the text a handle read or wrote: Project.text).
    project = Project(project.root, project.model, text=toml.read_text())
    screen_glance.save_screen(project, glance_path(project), kept)
    assert screen_glance.load_screen(forecast_project) == kept
    seen = _second_start(forecast_project, tmp_path)
    assert "antenna_height_m" in seen["failed"]
    failed = _text(seen["failed_screen"])
    assert "antenna_height_m" in failed and "samples x 13 epochs" not in failed and "no project open" in failed
    drawn = _open_headless(monkeypatch, tmp_path)
    assert main(["open", str(forecast_project)]) == 1
    assert drawn == [True] and "antenna_height_m" in capsys.readouterr().err


def _warm_and_as_drawn(seen: dict) -> str:
    """The first frame of a start was the kept screen (no project model imported for it), and the
    very screen the validated project then drew; its text."""
    assert "full_screen" in seen, "a cold start: no screen kept for it"
    assert seen["model_at_full_screen"] == [] and seen["full_screen_set"] is True
    assert seen["full_screen"] == seen["validated_screen"]
    return _text(seen["full_screen"])


async def test_the_start_after_a_save_in_the_app_is_warm_and_draws_the_saved_project(forecast_project, tmp_path):
    # A save rewrites project.toml, which the kept screen is keyed to: the start after it was a
    # cold one until the save kept the screen a fresh start of the saved project draws.
    from app_fixtures import open_and_wait
    from geoloc_studio.app import edits
    from geoloc_studio.app.studio import GeolocApp

    app = GeolocApp(forecast_project)
    async with app.run_test(size=(120, 40)) as pilot:
        await open_and_wait(pilot, checks=False)
        s = app.session
        assert s.dirty  # the cached forecast's proposals, not saved yet
        first, last = s.ordered_segments[0], s.ordered_segments[-1]
        s.edit("note", edits.set_note(s.segments, first.id, "under the bridge"), first.id)
        # The session's own state, which a fresh start does not have: the cursor far along the
        # route, the last segment selected.
        app.move_cursor(s.first_sample_in(last))
        assert s.selected_id == last.id and s.cursor_m > 0
        assert app.action_save() and not s.dirty
        live = f"cursor {s.cursor_m:.1f} m"
    s.keeping.join(60)  # (kept in a thread: it hashes every input file)
    full = _warm_and_as_drawn(_second_start(forecast_project, tmp_path))
    # The saved project's screen: its segments and the forecast, saved (the first open's were
    # unsaved proposals), the cursor at the start and the first segment selected.
    assert "samples x 13 epochs" in full and f"{len(s.segments)} ({len(s.segments)} visual)" in full
    assert "cursor 0.0 m" in full and f"selected {first.id}" in full
    assert "unsaved" not in full and live not in full and f"selected {last.id}" not in full


def test_the_start_after_a_map_build_records_itself_is_warm(forecast_project, tmp_path):
    # A map build records itself in project.toml's map_builds (queued, then done or failed), from
    # the app's job thread or the CLI: each start after it was a cold one.
    from geoloc_studio.mapping.jobs import record_build
    from geoloc_studio.project import Project

    _first_start(forecast_project, tmp_path)
    seg = Project.load(forecast_project).model.segments
    record_build(forecast_project, seg[0].id if seg else "seg001", "drive1", "failed")
    assert "drive1" in (forecast_project / "project.toml").read_text()
    _warm_and_as_drawn(_second_start(forecast_project, tmp_path))


async def test_the_start_after_a_forecast_run_in_the_app_is_warm_and_shows_it(small_project, tmp_path):
    # The app's forecast (`f`) rewrites the cache and its glance, which the kept screen is keyed
    # to: the start after it was a cold one.
    from app_fixtures import open_and_wait, wait_until
    from geoloc_studio.app.studio import GeolocApp

    app = GeolocApp(small_project)
    async with app.run_test(size=(120, 40)) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("f")
        await wait_until(pilot, lambda: app.session.data.forecast is not None, 120, "the forecast")
    app.session.keeping.join(60)
    full = _warm_and_as_drawn(_second_start(small_project, tmp_path))
    assert "samples x 13 epochs" in full and "forecast loaded from the cache" in full
