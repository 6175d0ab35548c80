"""The Drives tab: the project's recorded drives, which segments each covers, adding a drive."""

from __future__ import annotations

import threading
import time
from pathlib import Path

from rich.text import Text
from textual import on, work
from textual.app import ComposeResult
from textual.widget import Widget
from textual.worker import Worker, get_current_worker

from geoloc_studio.app.actions import Action
from geoloc_studio.app.messages import DriveChosen, DrivesProgress
from geoloc_studio.app.panes.base import Pane
from geoloc_studio.app.session import Change
from geoloc_studio.app.widgets.drives_panel import DrivesPanel, DrivesTable
from geoloc_studio.app.workers import posted_by_current, reported


class DrivesPane(Pane):
    ACTIONS = [
        Action("d", "toggle_track", "Show/hide the selected drive's GNSS track on the Route map", "Drives"),
    ]
    WORKER_LABELS = {"drives": "reading the drives failed", "drive_add": "drive add"}

    def __init__(self) -> None:
        super().__init__(id="drives-pane")
        self.panel = DrivesPanel(id="drives-panel")
        self._read_worker: Worker | None = None
        self._read_cancel = threading.Event()

    def compose(self) -> ComposeResult:
        yield self.panel

    @property
    def table(self) -> DrivesTable:
        return self.panel.table

    def focus_target(self) -> Widget:
        return self.table

    def show_changes(self, changes: Change) -> None:
        s = self.session
        if changes & Change.PROJECT and s.drives is None:
            # Once read, the line keeps what the read ended with: this tab is first shown later (it
            # said "reading the drives ... 0%" over the drives it had read).
            self.panel.progress(0.0, "reading the drives ...")
        if s.project is None or s.drives is None:
            return  # still reading; the progress line says so
        if changes & (Change.PROJECT | Change.DRIVES | Change.SEGMENTS | Change.JOBS):
            problems = [(d.name, d.error) for d in s.drives if d.error]
            self.panel.show(s.drives, s.drive_selected, problems, s.show_track)
            segs = s.ordered_segments
            names = [d.name for d in s.readable_drives()]
            cells: dict[str, dict] = {x.id: {} for x in segs}
            for r in s.coverage(segs):
                cells[r.segment_id][r.drive] = (r.frames, r.covered_share)
            rows = [(x.id, x.start_m, x.end_m, x.mode, cells[x.id], self._build_text(x.id)) for x in segs]
            self.panel.coverage(names, rows, float(s.settings.margin_m))

    def _build_text(self, segment_id: str) -> Text:
        s = self.session
        j = s.active_job_for(segment_id)
        if j is not None:
            return Text(f"{j.status} ← {j.drive} (Jobs tab)", style="bold yellow")
        b = s.last_build_of(segment_id)
        if b is None:
            return Text("-", style="dim")
        style = {"done": "bold green", "failed": "bold red"}.get(b.status, "yellow")
        return Text(f"{b.status} ← {b.drive}" + (f" ({b.map_pack})" if b.map_pack else ""), style=style)

    # ------------------------------------------------------------------ reading the drives
    def read_drives(self, select: str | None = None) -> None:
        # Cancelling the exclusive worker only marks it: its thread stops at its next drive once
        # this event is set, instead of reading every drive to the end for nothing.
        self._read_cancel.set()
        self._read_cancel = threading.Event()
        self._read_worker = self._read(self.session.project, select, self._read_cancel)

    @work(thread=True, exclusive=True, name="drives", exit_on_error=False)
    def _read(self, project, select: str | None, cancel: threading.Event):
        from geoloc_studio.drives.project_drives import inspect_project_drives

        worker = get_current_worker()
        last = [0.0]

        def progress(fraction: float, text: str) -> None:
            now = time.perf_counter()
            if now - last[0] > 0.1 or fraction >= 1.0:
                last[0] = now
                self.post_message(DrivesProgress(worker, fraction, text))

        return inspect_project_drives(project, progress=progress, cancel=cancel), select

    @on(DrivesProgress)
    def _progress(self, message: DrivesProgress) -> None:
        # A re-read cancels the old read (exclusive), whose thread runs on to the end of
        # inspect_project_drives: what it posts after the new read is done would overwrite its text.
        if not posted_by_current(message.worker, self._read_worker):
            return
        self.panel.progress(message.fraction, message.text)

    def drives_done(self, outcome) -> None:
        drives, select = outcome
        n_bad = sum(d.info is None for d in drives)
        self.panel.progress(None, f"{n_bad} of {len(drives)} drive(s) missing or unreadable" if n_bad else "", "yellow")
        for d in drives:
            if d.error:
                self.report("warning", f"drive {d.name}: {d.error}", notify=False)
        self.changed(self.session.take_drives(drives, select))

    def drives_failed(self, text: str, cancelled: bool) -> None:
        current = self._read_worker
        if cancelled and current is not None and not current.is_cancelled and not current.is_finished:
            return  # replaced by a re-read under way: its drives, not an empty table, come next
        self.panel.progress(None, f"reading the drives failed: {text}", "bold red")
        self.changed(self.session.take_drives([]))

    @on(DriveChosen)
    def _drive_chosen(self, message: DriveChosen) -> None:
        s = self.session
        if message.name == s.drive_selected:
            return
        s.drive_selected = message.name
        d = s.drive(message.name)
        if d is not None and d.info is None:
            self.notify(f"drive {d.name}: {d.error}", severity="warning", timeout=6)
        self.changed(Change.DRIVES)

    def action_toggle_track(self) -> None:
        s = self.session
        s.show_track = not s.show_track
        if s.show_track and s.track_layer() is None:
            self.notify("no readable drive selected: pick one on the Drives tab (5)", severity="warning", timeout=4)
        self.changed(Change.DRIVES)

    # ------------------------------------------------------------------ adding a drive
    @on(DrivesPanel.AddRequested)
    def _add_requested(self, message: DrivesPanel.AddRequested) -> None:
        self.add_drive(message.path, message.name)

    def add_drive(self, path: str, name: str | None = None) -> None:
        """Read the MCAP file at ``path`` and record it in the project (as ``geoloc-studio drive add``)."""
        project = self.session.project
        if project is None:
            self.notify("open a project first", severity="warning")
            return
        self.panel.progress(0.0, f"reading {path} ...")
        self._add(project, path, name)

    @work(thread=True, exclusive=True, name="drive_add", exit_on_error=False)
    def _add(self, project, path: str, name: str | None):
        from geoloc_studio.drives.project_drives import add_drive
        from geoloc_studio.project import Project

        # A copy to register on: the live model belongs to the UI thread, which applies the entry.
        scratch = Project(project.root, project.model.model_copy(deep=True))
        return add_drive(scratch, Path(path) if Path(path).is_absolute() else project.root / path, name)

    def drive_add_failed(self, text: str, cancelled: bool) -> None:
        self.panel.progress(None, f"drive add failed: {text}", "bold red")

    def drive_add_done(self, outcome) -> None:
        entry, info = outcome
        s = self.session
        with reported(self, "drive add"):
            s.register_drive(entry)
            self.panel.clear_add()
            self.table.focus()  # give the pane's keys back from the path field
            warn = f"; {len(info.warnings)} warning(s) in the log" if info.warnings else ""
            self.report("done", f"added drive {entry.name} ({entry.path}): {info.image['decodable']} frames, "
                                f"{info.gnss['count']} GNSS fixes; saved {s.project.file.name}{warn}")
            for w in info.warnings:
                self.report("warning", f"drive {entry.name}: {w}", notify=False)
            self.changed(Change.CHECKS)
            self.read_drives(select=entry.name)
