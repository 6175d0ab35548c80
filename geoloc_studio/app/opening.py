"""How the studio starts and opens projects: the first screen at once, the rest in a worker.

The first frame shows what ``project.toml`` says (``screens/start.py``: Textual and ``tomllib``
only). Then the open worker imports the main screen's modules (numpy, pydantic, the forecast
package, every pane) and reads the project off the UI thread; the main screen replaces the first
one when it is done. Start-up is measured by ``benchmarks/bench_app.py`` at three moments:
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

    async def on_mount(self) -> None:
        if self.user_config.theme in self.available_themes:
            self.theme = self.user_config.theme
        if self._config_note:
            self.report("warning", self._config_note, notify=False)
        if self.project_path is None:
            await self._show_main()
            self.report("info", "no project: open one with ctrl+o or create one with ctrl+n")
            self.call_after_refresh(self._main.build_hidden_panes)
            return
        from geoloc_studio.app.screens.start import StartScreen, peek_project

        # The project's name and inputs from its TOML at once; the open worker starts after that
        # frame (its imports would hold the interpreter while the frame is drawn).
        peek = peek_project(self.project_path)
        self.sub_title = f"opening {peek.name if peek else self.project_path} ..."
        self.push_screen(StartScreen(self.project_path, peek))
        self.call_after_refresh(self._first_painted)

    def _first_painted(self) -> None:
        self.first_paint.set()
        self.open_project(self.project_path)

    async def _show_main(self) -> None:
        """Make the main screen (the panes' modules are loaded by now, or here) and show it."""
        if self._main is not None:
            return
        from geoloc_studio.app.panes import view_actions
        from geoloc_studio.app.screens.main import MainScreen
        from geoloc_studio.app.screens.start import StartScreen

        for b in bindings(view_actions()):
            self.bind(b.key, b.action, description=b.description, show=b.show)
        main = MainScreen()
        if isinstance(self.screen, StartScreen):
            await self.switch_screen(main)
        else:
            await self.push_screen(main)
        self._main = main
        # Another program (the CLI, an editor, a second app) may save the project meanwhile.
        self._disk_noticed: tuple = ()
        self.set_interval(DISK_POLL_S, self.watch_project_file)
        self._theme_loaded = True
        for level, text, detail, notify in self._early_reports:
            self.report(level, text, detail=detail, notify=notify)
        self._early_reports.clear()

    def check_action(self, action: str, parameters: tuple) -> bool | None:
        # Before the main screen only quitting makes sense (there is no project to act on yet).
        return self._main is not None or action == "quit"



    def open_project(self, path: Path) -> None:
        self.sub_title = f"opening {path} ..."
        self._open(path)

    @work(thread=True, exclusive=True, name="open", exit_on_error=False)
    def _open(self, path: Path):
        # The main screen's modules (numpy, pydantic, the panes) load here, off the UI thread.
        import geoloc_studio.app.screens.main  # noqa: F401
        from geoloc_studio.app.loader import load_studio_data
        from geoloc_studio.project import Project

        try:
            project = Project.load(path)
        except Exception as exc:
            if self._main is None:
                self.startup_error = exc
            raise
        return project, load_studio_data(project)

    def open_failed(self, text: str, cancelled: bool) -> None:
        if self.startup_error is not None and self.exit_on_startup_error:
            self.exit(return_code=1)
            return
        self.call_next(self._open_failed)

    async def _open_failed(self) -> None:
        await self._show_main()
        self.sub_title = "no project"
        self.call_after_refresh(self.main.build_hidden_panes)

    def open_done(self, outcome) -> None:
        self.call_next(self._opened, outcome)

    async def _opened(self, outcome) -> None:
        await self._show_main()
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
        self.call_after_refresh(self._first_paint_done)

    async def _first_paint_done(self) -> None:
        from geoloc_studio.app.panes.drives import DrivesPane

        self.screen_drawn.set()
        # The settings' input fields replace their text in the next frame, then the hidden tabs mount.
        await self.overview.settings_form.build_fields()
        self.call_after_refresh(self.ready.set)
        self.call_after_refresh(self.main.build_hidden_panes)
        # The checks re-read every input: start them once the screen is up, not before.
        self.overview.start_checks()
        self.main.pane(DrivesPane).read_drives()
        if self.autorun_forecast and self.session.forecast is None:
            self.autorun_forecast = False
            self.report("info", "no cached forecast: running it now (escape cancels)")
            self.action_run_forecast()
