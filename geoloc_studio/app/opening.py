"""How the studio starts and opens projects: the main screen at once, the project in a worker.

The first frame is the main screen itself, its Overview showing what ``project.toml`` says
(``app/peek.py``, ``tomllib``); the app's modules import no numpy and no pydantic for it, and
the hidden tabs' panes are imported and made later. The open worker then reads and checks
the project (numpy, pydantic, the cached forecast) off the UI thread, and the same Overview
fills in. Start-up is measured by ``benchmarks/bench_app.py`` at three moments:
``first_paint``, ``screen_drawn`` and ``ready`` (events on the app).
"""

from __future__ import annotations

from pathlib import Path

from textual import work

from geoloc_studio.app.actions import bindings
from geoloc_studio.app.changes import Change
from geoloc_studio.app.workers import reported

#: How often the app looks whether another program saved the project file (a read and a compare).
DISK_POLL_S = 2.0


class Opening:
    """Mixin of :class:`GeolocApp`: start-up and opening a project."""

    _theme_loaded = False
    #: Set by the CLI: a project that does not open at start ends the app (the CLI prints why).
    exit_on_startup_error = False

    #: The project given at start is being read: only quitting acts (there is nothing to act on yet).
    _starting = False

    async def on_mount(self) -> None:
        from geoloc_studio.app.panes import view_actions
        from geoloc_studio.app.screens.main import MainScreen

        if self.user_config.theme in self.available_themes:
            self.theme = self.user_config.theme
        for b in bindings(view_actions()):
            self.bind(b.key, b.action, description=b.description, show=b.show)
        # The main screen is the first frame (its first tab mounted, the others when shown).
        # (Returned by get_default_screen instead of pushed, its CSS_PATH was not applied.)
        self._main = MainScreen()
        await self.push_screen(self._main)
        # Another program (the CLI, an editor, a second app) may save the project meanwhile.
        self._disk_noticed: tuple = ()
        self.set_interval(DISK_POLL_S, self.watch_project_file)
        self._theme_loaded = True
        peek = None
        if self.project_path is not None:
            from geoloc_studio.app.peek import peek_project

            self._starting = True
            peek = peek_project(self.project_path)
            self.sub_title = f"opening {peek.name if peek else self.project_path} ..."
        if self._config_note:
            self.report("warning", self._config_note, notify=False)
        if self.project_path is None:
            self.report("info", "no project: open one with ctrl+o or create one with ctrl+n")
            self.call_after_refresh(self._main.build_hidden_panes)
            return
        # The project's name and inputs from its TOML in the Overview at once; the open worker
        # starts after that frame (its imports would hold the interpreter while it is drawn).
        self.overview.inputs.show_peek(peek, self.project_path)
        self.call_after_refresh(self._first_painted)

    def _first_painted(self) -> None:
        self.first_paint.set()
        self.open_project(self.project_path)

    def check_action(self, action: str, parameters: tuple) -> bool | None:
        # While the first project loads only quitting acts; the other keys show, greyed (None),
        # so that the footer keeps its layout when they come alive.
        return True if not self._starting or action == "quit" else None

    def _started(self) -> None:
        if self._starting:
            self._starting = False
            self.refresh_bindings()

    def open_project(self, path: Path) -> None:
        self.sub_title = f"opening {path} ..."
        self._open(path)

    @work(thread=True, exclusive=True, name="open", exit_on_error=False)
    def _open(self, path: Path):
        # The project model (pydantic), numpy and the forecast package load here, off the UI thread.
        from geoloc_studio.app.loader import load_studio_data
        from geoloc_studio.project import Project

        try:
            project = Project.load(path)
        except Exception as exc:
            if self._starting:
                self.startup_error = exc
            raise
        return project, load_studio_data(project)

    def open_failed(self, text: str, cancelled: bool) -> None:
        if self.startup_error is not None and self.exit_on_startup_error:
            self.exit(return_code=1)
            return
        self.call_next(self._open_failed)

    def _open_failed(self) -> None:
        self._started()
        self.sub_title = "no project"
        self.call_after_refresh(self.main.build_hidden_panes)

    def open_done(self, outcome) -> None:
        self.call_next(self._opened, outcome)

    def _opened(self, outcome) -> None:
        self._started()
        project, data = outcome
        for note in self.session.open(project, data):
            self.report("info", note)
        for err in data.errors:
            self.report("error", err)
        self.refresh_panes(Change.everything())
        self.report("info", f"opened {project.file}")
        self.user_config.add_recent(project.root)
        with reported(self, "saving the recent projects"):
            self.user_config.save()
        self.call_after_refresh(self._full_screen_drawn)

    async def _full_screen_drawn(self) -> None:
        self.screen_drawn.set()
        # The settings' input fields replace their text in the next frame.
        await self.overview.settings_form.build_fields()
        self.call_after_refresh(self._fields_drawn)

    def _fields_drawn(self) -> None:
        from geoloc_studio.app.panes.drives import DrivesPane

        self.ready.set()
        # Then the hidden tabs mount, one per frame; the checks re-read every input and the drives
        # are scanned in threads, started only now: before, they slowed the frames above.
        self.call_after_refresh(self.main.build_hidden_panes)
        self.overview.start_checks()
        self.main.pane(DrivesPane).read_drives()
        if self.autorun_forecast and self.session.forecast is None:
            self.autorun_forecast = False
            self.report("info", "no cached forecast: running it now (escape cancels)")
            self.action_run_forecast()
