"""The Textual app: opens a project into a :class:`Session` and hands every change to the panes.

The app owns what is project-wide (opening, saving, quitting, undo, the forecast key, the tabs)
and applies what the widgets ask for (cursor, epoch, segment choice) to the session. Everything
a tab shows and does lives in its pane module under ``app/panes``.
"""

from __future__ import annotations

import functools
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from textual import on
from textual.app import App, SystemCommand
from textual.screen import Screen

from geoloc_studio.app.actions import APP_ACTIONS, bindings
from geoloc_studio.app.changes import Change
from geoloc_studio.app.messages import BuildRequested, Changed, CursorMoved, EpochChosen, SegmentChosen, TabShown
from geoloc_studio.app.opening import Opening
from geoloc_studio.app.user_config import UserConfig
from geoloc_studio.app.workers import WorkerOutcomes, reported

# Loaded with the main screen, which is made in on_mount (the panes' modules import numpy and
# the project model only inside the functions that need them: those load in the open worker's thread).
if TYPE_CHECKING:
    from geoloc_studio.app.panes.base import Pane
    from geoloc_studio.app.panes.log import LogPane
    from geoloc_studio.app.panes.overview import OverviewPane
    from geoloc_studio.app.screens.main import MainScreen
    from geoloc_studio.app.session import Session

class GeolocApp(Opening, WorkerOutcomes, App):
    """``GeolocApp(path)`` opens the project folder (or ``project.toml``) at ``path``."""

    CSS_PATH = "studio.tcss"
    TITLE = "geoloc-studio"
    BINDINGS = bindings(APP_ACTIONS)  # and a digit per tab, bound with the main screen
    WORKER_LABELS = {"open": "opening the project failed", "open_rest": "opening the project failed"}

    def __init__(self, project_path: str | Path | None = None, *, run_forecast: bool = False, watch_css: bool = False,
                 build_config=None):
        """``run_forecast``: start the forecast right after opening when none is cached (the demo).

        ``build_config``: the ``geoloc_studio.mapping.build.BuildConfig`` of map builds (default settings if None).
        """
        super().__init__(watch_css=watch_css)
        self._build_config = build_config
        self._session: Session | None = None
        self._main: MainScreen | None = None
        self.project_path = Path(project_path) if project_path else None
        self.autorun_forecast = run_forecast
        # Set once the project's name and inputs are on screen (read from project.toml, not yet checked).
        self.first_paint = threading.Event()
        self.screen_drawn = threading.Event()  # the project's first tab is drawn (the settings as text)
        self.ready = threading.Event()  # ... and its fields can be edited (benchmarks, tests)
        self.startup_error: BaseException | None = None  # why the project given at start did not open
        self._quit_armed = 0.0
        self.viewer_service = None  # geoloc_studio.viewer.ViewerService, made by the first "inspect in 3D" key
        self.user_config, self._config_note = UserConfig.load()

    # ------------------------------------------------------------------ the screen and its panes
    @property
    def session(self) -> Session:
        if self._session is None:
            from geoloc_studio.app.session import Session

            self._session = Session(self._build_config)
        return self._session

    @property
    def main(self) -> MainScreen:
        return self._main

    @property
    def overview(self) -> OverviewPane:
        from geoloc_studio.app.panes.overview import OverviewPane

        return self.main.pane(OverviewPane)

    @property
    def log_pane(self) -> LogPane:
        from geoloc_studio.app.panes.log import LogPane

        return self.main.pane(LogPane)

    def watch_theme(self, theme: str) -> None:
        """Keep the chosen theme for the next start; the panes' text colours follow it."""
        if not self._theme_loaded:
            return
        if theme != self.user_config.theme:
            self.user_config.theme = theme
            with reported(self, "saving the theme"):
                self.user_config.save()
        if self._session is not None and self.session.project is not None:
            self.refresh_panes(Change.SKY | Change.CURSOR)

    def refresh_panes(self, changes: Change) -> None:
        """Hand ``changes`` to every pane, then redraw the status line and the title."""
        if changes:
            for pane in self.main.panes:
                pane.take_changes(changes)
        self._refresh_status()

    def notify(self, message: str, *, title: str = "", severity="information", timeout: float | None = None,
               markup: bool = False) -> None:
        """Every toast as plain text, whatever a widget's ``notify`` passes on: they carry paths and
        messages from the user's files ("segments[0].id", "[network]", a folder "[/old]"), which as
        markup vanished or raised MarkupError and ended the app."""
        super().notify(message, title=title, severity=severity, timeout=timeout, markup=False)

    def report(self, level: str, text: str, *, detail: str = "", notify: bool = True) -> None:
        """Log a message (and the full detail); errors and warnings also pop up as notifications."""
        self.main.write_log(level, text, detail)
        if notify and level in ("error", "warning"):
            self.notify(text, severity="error" if level == "error" else "warning", timeout=8)
        elif notify and level == "done":
            self.notify(text, timeout=4)

    def _refresh_status(self) -> None:
        s = self.session
        if s.project is None:
            self.main.status.show_text("no project open")
            return
        sel = s.selected_segment()
        self._show_status(s.project.root, s.project.model.name, s.dirty, s.cursor_m, sel.id if sel else None)

    def _show_status(self, root: Path, name: str, dirty: bool, cursor_m: float, selected: str | None) -> None:
        """The title and the status line of the project ``name`` in folder ``root``."""
        self.sub_title = f"{name} ({_home_short(root)}){'  ● unsaved' if dirty else ''}"
        self.main.status.show(name, dirty, cursor_m, selected)

    # ------------------------------------------------------------------ what the panes and widgets ask for
    @on(Changed)
    def _changed(self, message: Changed) -> None:
        if message.label:
            self.report("info", message.label)
        self.refresh_panes(message.changes)

    def move_cursor(self, index: int) -> None:
        self.refresh_panes(self.session.move_cursor(index))

    @on(CursorMoved)
    def _cursor_moved(self, message: CursorMoved) -> None:
        self.move_cursor(message.index)

    @on(EpochChosen)
    def _epoch_chosen(self, message: EpochChosen) -> None:
        self.refresh_panes(self.session.set_epoch(message.index))

    @on(SegmentChosen)
    def _segment_chosen(self, message: SegmentChosen) -> None:
        if not self.main.is_attached:
            return  # a late highlight while the app shuts down
        s = self.session
        changes = s.select(message.segment_id)
        seg = s.selected_segment()
        if message.goto and seg is not None and s.samples is not None:
            changes |= s.goto_segment(seg)
        self.refresh_panes(changes)

    @on(BuildRequested)
    def _build_requested(self, message: BuildRequested) -> None:
        from geoloc_studio.app.panes.jobs import JobsPane

        self.main.pane(JobsPane).queue_build(message.segment_id, message.drive)
        self.action_show_tab("jobs")

    # ------------------------------------------------------------------ tabs and help
    def action_show_tab(self, tab: str) -> None:
        self.main.tabs.active = tab

    @on(TabShown)
    async def _tab_activated(self, event: TabShown) -> None:
        pane = await self.main.mounted_pane(event.tab)
        if pane is not None:
            pane.reveal()
        target = pane.focus_target() if pane is not None else None
        if target is not None:
            target.focus()
        else:
            self.set_focus(None)

    def action_help(self) -> None:
        from geoloc_studio.app.screens.help import HelpScreen

        self.push_screen(HelpScreen())

    def get_system_commands(self, screen: Screen):
        yield from super().get_system_commands(screen)
        if self._main is None:
            return
        from geoloc_studio.app.panes import all_actions

        for pane_cls, a in all_actions():
            if a.action == "quit":
                continue  # the default palette already offers Quit
            pane = self.main.pane(pane_cls) if pane_cls is not None else None
            yield SystemCommand(a.title, f"keys: {a.shown_keys}", functools.partial(self._run_command, pane, a.action))

    def _run_command(self, pane: Pane | None, action: str) -> None:
        if pane is not None:
            self.action_show_tab(pane.TAB)
        self.call_after_refresh(self.run_action, action, pane)

    # ------------------------------------------------------------------ forecast, undo, save
    def action_run_forecast(self) -> None:
        self.overview.run_forecast()

    def action_cancel_forecast(self) -> None:
        self.overview.cancel_forecast()

    def action_undo(self) -> None:
        self._step_history(False)

    def action_redo(self) -> None:
        self._step_history(True)

    def _step_history(self, forward: bool) -> None:
        done = self.session.step_history(forward)
        if done is None:
            self.notify(f"nothing to {'redo' if forward else 'undo'}", timeout=2)
            return
        self.report("info", f"{'redid' if forward else 'undid'}: {done.label}")
        self.refresh_panes(Change.SEGMENTS | Change.SELECTION)

    def watch_project_file(self) -> None:
        """Notice a project file saved by another program: follow it when nothing is unsaved here,
        else say so once and offer the choices (ctrl+s merges, ctrl+r reloads)."""
        s = self.session
        if s.project is None or s.history is None:
            return
        keys = s.disk_changes()
        if not keys:
            self._disk_noticed = ()
            return
        if tuple(keys) == self._disk_noticed:
            return
        self._disk_noticed = tuple(keys)
        where = ", ".join(keys)
        if "(unreadable)" in keys:
            self.report("warning", f"{s.project.file} was changed on disk and cannot be read now; saving here "
                                   "would replace it (ctrl+r reloads once it is fixed)")
            return
        if s.dirty and any(not k.startswith("map_builds") for k in keys):
            self.report("warning", f"{s.project.file.name} changed on disk ({where}): ctrl+s merges your unsaved "
                                   "edits into it (refused if the same value changed on both sides); ctrl+r reloads "
                                   "and drops your edits")
            return
        with reported(self, "reload"):
            changes = s.take_disk_changes()
            self._disk_noticed = ()
            if any(not k.startswith("map_builds") for k in keys):
                self.report("info", f"{s.project.file.name} changed on disk ({where}): taken in")
            self.refresh_panes(changes)

    def action_reload_project(self) -> None:
        s = self.session
        if s.project is None:
            return
        with reported(self, "reload"):
            dropped = s.dirty
            changes = s.reload_from_disk()
            self._disk_noticed = ()
            self.report("done", f"reloaded {s.project.file}" + (" (unsaved edits dropped)" if dropped else ""))
            self.refresh_panes(changes)

    def action_save(self) -> bool:
        s = self.session
        if s.project is None or s.history is None:
            return False
        with reported(self, "save"):
            s.save()
            self.report("done", f"saved {s.project.file}")
            self.refresh_panes(Change.SAVED)
            return True
        return False

    # ------------------------------------------------------------------ quitting, other projects
    async def action_quit(self) -> None:
        from geoloc_studio.app.screens.confirm import QuitScreen

        s = self.session
        active = s.active_jobs()
        if active and time.monotonic() - self._quit_armed > 5.0:
            self._quit_armed = time.monotonic()
            self.notify(f"{len(active)} map build(s) queued or running: press q again to cancel them and quit",
                        severity="warning", timeout=5)
            return
        for job in active:
            job.cancel()
        if not s.dirty:
            self.exit()
            return

        def chosen(choice: str) -> None:
            if choice == "save":
                if self.action_save():
                    self.exit()
            elif choice == "discard":
                self.exit()

        where = f"{s.project.root.name}/{s.project.file.name}"
        self.push_screen(QuitScreen(f"{where} has unsaved edits (the last one: {s.history.current.label})."), chosen)

    def action_open_project(self) -> None:
        from geoloc_studio.app.screens.open_project import OpenProjectScreen

        s = self.session
        if s.active_jobs():
            self.notify("map builds are running for this project: wait for them or cancel them (ctrl+x)", severity="warning")
            return

        def done(path: Path | None) -> None:
            if path:
                self.open_project(path)

        start = s.project.root.parent if s.project else Path.cwd()
        recent = [p for p in self.user_config.existing_recent() if s.project is None or p != s.project.root.resolve()]
        self._unsaved_then("open", lambda: self.push_screen(OpenProjectScreen(start, recent), done))

    def action_new_project(self) -> None:
        from geoloc_studio.app.screens.new_project import NewProjectScreen

        def done(values: dict | None) -> None:
            if values:
                with reported(self, "new project"):
                    self._create_project(values)

        self._unsaved_then("create", lambda: self.push_screen(NewProjectScreen(), done))

    def _unsaved_then(self, verb: str, then) -> None:
        """Run ``then`` now, or after asking what becomes of the unsaved edits (save, discard, stay)."""
        from geoloc_studio.app.screens.confirm import QuitScreen

        s = self.session
        if not s.dirty:
            then()
            return

        def chosen(choice: str) -> None:
            if choice == "discard" or (choice == "save" and self.action_save()):
                then()

        where = f"{s.project.root.name}/{s.project.file.name}"
        self.push_screen(QuitScreen(f"{where} has unsaved edits (the last one: {s.history.current.label}).", verb), chosen)

    def _create_project(self, values: dict) -> None:
        from geoloc_studio.project.create import create_project

        project = create_project(values["folder"], values["route"], values["dsm"], values["tle"])
        self.report("done", f"created {project.file}")
        self.open_project(project.root)

    def on_unmount(self) -> None:
        from geoloc_studio.app.panes.jobs import JobsPane

        jobs = self._main.made(JobsPane.TAB) if self._main is not None else None
        if jobs is not None:
            jobs.cancel_all()
        if self.viewer_service is not None:
            self.viewer_service.close()


def _home_short(path: Path) -> str:
    """``path`` with the home folder written ``~`` (the title has little room)."""
    try:
        return "~/" + str(Path(path).resolve().relative_to(Path.home()))
    except ValueError:
        return str(path)
