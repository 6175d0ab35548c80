"""How the studio starts and opens projects: the main screen at once, the project in a worker.

The first frame is the main screen itself, its Overview showing what ``project.toml`` says
(``app/peek.py``, ``tomllib``); the app's modules import no numpy and no pydantic for it, and
the hidden tabs' panes are imported and made later. The open worker then reads and checks
the project (pydantic) off the UI thread, and the same Overview fills in. For the project
given at start the forecast's numbers come from its glance (``forecast/glance.py``, JSON beside
the cache, keyed by the same inputs hash): no numpy before the full screen. What the Overview
does not show comes after that screen is drawn, in a second worker: PROJ's check of the CRS
(pyproj, 0.05 s), the forecast's arrays and the route samples (numpy, 0.12 s) and the DSM
overview the Route map draws (a raster read when not cached). Without a fitting glance the
open worker reads the cache itself, as before, and writes the glance for the next start.
From a project's second start on, the first frame is its whole start screen as it was
kept when it last opened or was saved (``geoloc_studio/screen_glance.py``, standard library only;
computed by ``forecast/start_screen.py``: the Overview, the status line and the title), drawn
before pydantic is imported; the model then redraws it (the same screen), and a load error
replaces it.
Until the CRS has passed it is marked "checking", only quitting acts and the settings are
text; a CRS that fails ends ``geoloc-studio open`` with the same error as before. Start-up is
measured by ``benchmarks/bench_app.py`` at three moments: ``first_paint``, ``screen_drawn`` and
``ready`` (events on the app).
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

    #: Called once when start-up is over: the settings editable, or the project given at start did
    #: not open (or none was given). The CLI resumes Python's cycle collector with it (cli/open.py).
    on_started = None

    def _start_over(self) -> None:
        callback, self.on_started = self.on_started, None
        if callback is not None:
            callback()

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
        # The screen kept from the project's last start, else the project's name and inputs from its
        # TOML, in the Overview, and the keys greyed, before the screen mounts: set after, they cost
        # its first frame a second layout and redraw. The open worker starts after that frame (its
        # imports would hold the interpreter while it is drawn).
        self._starting = self.project_path is not None
        if self.project_path is not None:
            from geoloc_studio.screen_glance import load_screen

            screen = load_screen(self.project_path)
            if screen is not None:
                self._show_kept(screen)
            else:
                from geoloc_studio.app.peek import peek_project

                peek = peek_project(self.project_path)
                self.sub_title = f"opening {peek.name if peek else self.project_path} ..."
                self.overview.inputs.show_peek(peek, self.project_path)
                # Room for the Overview's scrollbars from the first frame (overview.tcss, "-peek").
                self.overview.add_class("-peek")
        await self.push_screen(self._main)
        # Another program (the CLI, an editor, a second app) may save the project meanwhile.
        self._disk_noticed: tuple = ()
        self.set_interval(DISK_POLL_S, self.watch_project_file)
        self._theme_loaded = True
        if self._config_note:
            self.report("warning", self._config_note, notify=False)
        if self.project_path is None:
            self.report("info", "no project: open one with ctrl+o or create one with ctrl+n")
            self.call_after_refresh(self._main.build_hidden_panes)
            self._start_over()
            return
        self.call_after_refresh(self._first_painted)

    #: The first frame is the screen kept for this start (``geoloc_studio/screen_glance.py``):
    #: it stays until the project has loaded, greyed keys and all; an error replaces it.
    _glance_shown = False

    def _show_kept(self, screen: dict) -> None:
        # The whole start screen in the first frame cost it 0.02 s of CPU more than the peek's few
        # lines; drawn in the frame after, 0.1 s (that frame laid out and drew everything again).
        self._glance_shown = True
        from geoloc_studio.screen_glance import project_file

        self._show_status(project_file(Path(self.project_path)).parent, *screen["status"])
        self.overview.add_class("-kept")
        self.overview.show_glance(screen["overview"])

    def _first_painted(self) -> None:
        self.first_paint.set()
        if self._glance_shown:
            self.screen_drawn.set()  # (the open worker's project redraws it from the model: the same screen)
            self._open(self.project_path)
            return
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
        # The project model (pydantic) loads here, off the UI thread; at start with a fitting
        # forecast glance that is all (the forecast's arrays, numpy, come in _open_rest).
        from geoloc_studio.app.loader import glance_data, load_studio_data
        from geoloc_studio.project import Project

        # At start the CRS and the DSM overview come after the full screen (_open_rest); later opens read them here.
        later = self._starting
        try:
            project = Project.load(path, crs_later=later)
            data = (glance_data(project) if later else None) or load_studio_data(project, raster=not later)
            return project, data, later
        except Exception as exc:
            if self._starting:
                self.startup_error = exc
            raise

    def open_failed(self, text: str, cancelled: bool) -> None:
        if self.startup_error is not None and self.exit_on_startup_error:
            self.exit(return_code=1)
            return
        self.overview.remove_class("-peek")
        if self._glance_shown:
            # The screen kept from the last start is not this project's any more: its error instead.
            self._glance_shown = False
            self.overview.remove_class("-kept")
            self.overview.show_unopened(text)
            self.main.status.show_text("no project open")
        self.call_next(self._open_failed)

    def _open_failed(self) -> None:
        self._started()
        self._start_over()
        self.sub_title = "no project"
        self.call_after_refresh(self.main.build_hidden_panes)

    def open_done(self, outcome) -> None:
        self.call_next(self._opened, outcome)

    #: The open left the CRS check and the DSM overview to ``_open_rest`` (the project given at start).
    _rest_pending = False

    def _opened(self, outcome) -> None:
        project, data, self._rest_pending = outcome
        self._glance_shown = False
        if not self._rest_pending:
            self._started()
        for note in self.session.open(project, data):
            self.report("info", note)
        for err in data.errors:
            self.report("error", err)
        self.refresh_panes(Change.everything())
        self.report("info", f"opened {project.file}")
        self._log_forecast_warnings()
        if not self._rest_pending:
            self._remember(project, keep_screen=not data.errors)
        self.call_after_refresh(self._full_screen_drawn)

    def _log_forecast_warnings(self) -> None:
        """The opened project's cached forecast's warnings (what `geoloc-studio forecast` printed under
        its table: samples under a DSM surface, rays leaving the DSM, stale element sets), in the log:
        a forecast run in the app logs them as it finishes, a cached one was silent."""
        forecast = self.session.forecast
        if forecast is None or not forecast.warnings:
            return
        for w in forecast.warnings:
            self.report("warning", w, notify=False)
        self.report("info", f"the cached forecast has {len(forecast.warnings)} warning(s), in the log (7)")

    def _remember(self, project, keep_screen: bool) -> None:
        """The project among the recent ones (once it has opened: its CRS checked too), and
        (``keep_screen``: nothing went wrong) its start screen kept for its next start."""
        self.user_config.add_recent(project.root)
        with reported(self, "saving the recent projects"):
            self.user_config.save()
        from geoloc_studio.forecast.start_screen import keep, start_screen

        # The screen a fresh start draws, from the project and its forecast's glance (the same
        # function as after a save), not what is on screen now.
        s = self.session
        with reported(self, "keeping the start screen"):
            keep(project, start_screen(project, s.glance, s.route_length_m()) if keep_screen else None)

    async def _full_screen_drawn(self) -> None:
        self.screen_drawn.set()
        if self._rest_pending:
            s = self.session
            self._open_rest(s.project, s.forecast is None and s.glance is not None)
            return
        await self._build_fields()

    async def _build_fields(self) -> None:
        # The settings' input fields replace their text in the next frame (the form as at any start).
        self.overview.remove_class("-kept", "-peek")
        await self.overview.settings_form.build_fields()
        self.call_after_refresh(self._fields_drawn)

    @work(thread=True, exclusive=True, name="open_rest", exit_on_error=False)
    def _open_rest(self, project, arrays: bool):
        """PROJ's check of the CRS, then the DSM overview; with ``arrays`` (the screen showed the
        forecast's glance alone) also the forecast's arrays and the route samples (numpy)."""
        from geoloc_studio.app.loader import load_raster, load_studio_data

        try:
            project.check_crs()
        except Exception as exc:
            self.startup_error = exc
            raise
        return load_studio_data(project) if arrays else load_raster(project)

    def open_rest_done(self, outcome) -> None:
        self._rest_pending = False
        self._started()
        changes = Change.CHECKS | Change.RASTER  # the CRS no longer marked "checking"; the Route map gets its DSM
        if isinstance(outcome, tuple):  # (raster, errors); a StudioData when it read the arrays too
            self.session.data.raster, errors = outcome
        else:
            errors = outcome.errors
            changes |= self.session.take_arrays(outcome)
            self._log_forecast_warnings()
        for err in errors:
            self.report("error", err)
        self.refresh_panes(changes)
        self._remember(self.session.project, keep_screen=not errors)
        self.call_next(self._build_fields)

    def open_rest_failed(self, text: str, cancelled: bool) -> None:
        self._rest_pending = False
        if self.exit_on_startup_error:
            self.exit(return_code=1)
            return
        # The project did not open after all: nothing of it stays on screen or in the session.
        self._session = None
        self.overview.remove_class("-kept", "-peek")
        self.overview.show_unopened(text)
        self._refresh_status()
        self._open_failed()

    def _fields_drawn(self) -> None:
        from geoloc_studio.app.panes.drives import DrivesPane

        self.ready.set()
        self._start_over()
        # Then the hidden tabs mount, one per frame; the checks re-read every input and the drives
        # are scanned in threads, started only now: before, they slowed the frames above.
        self.call_after_refresh(self.main.build_hidden_panes)
        self.overview.start_checks()
        self.main.pane(DrivesPane).read_drives()
        if self.autorun_forecast and self.session.forecast is None:
            self.autorun_forecast = False
            self.report("info", "no cached forecast: running it now (escape cancels)")
            self.action_run_forecast()
