"""The Overview tab: the inputs and their checks, the forecast (run, progress, summary), its settings."""

from __future__ import annotations

import threading
import time

from textual import on, work
from textual.app import ComposeResult
from textual.containers import Horizontal, VerticalScroll
from textual.worker import Worker, get_current_worker

from geoloc_studio.app.messages import ForecastProgress, SettingsEdited
from geoloc_studio.app.panes.base import Pane
from geoloc_studio.app.session import Change
from geoloc_studio.app.widgets.forecast_panel import ForecastPanel
from geoloc_studio.app.widgets.inputs_panel import InputsPanel
from geoloc_studio.app.widgets.settings_form import SettingsForm
from geoloc_studio.app.workers import posted_by_current


class OverviewPane(Pane):
    WORKER_LABELS = {"forecast": "forecast failed", "checks": "input checks failed"}

    def __init__(self) -> None:
        super().__init__(id="overview-pane")
        self.inputs = InputsPanel(id="inputs")
        self.forecast_panel = ForecastPanel(id="forecast")
        self.settings_form = SettingsForm(id="settings")
        self._cancel = threading.Event()
        self._forecast_worker: Worker | None = None
        self._forecast_t0 = 0.0
        self._last_progress = ""
        self._elapsed_timer = None

    # Narrower than this, the inputs and the settings stack (at 80 columns, side by side, the
    # project panel was 12 columns wide and the forecast button off-screen).
    STACK_BELOW_COLUMNS = 120

    def on_resize(self) -> None:
        self.set_class(self.size.width < self.STACK_BELOW_COLUMNS, "-narrow")

    def compose(self) -> ComposeResult:
        with Horizontal(id="overview-row"):
            with VerticalScroll(id="overview-left"):
                yield self.inputs
                yield self.forecast_panel
            yield self.settings_form

    def show_changes(self, changes: Change) -> None:
        s = self.session
        if s.project is None:
            return
        if changes & Change.PROJECT:
            self.inputs.show(s.project, None)
            self._show_cached(s.glance is not None)  # (at start its arrays follow the full screen)
        if changes & (Change.PROJECT | Change.SEGMENTS):
            self.settings_form.show(s.settings)
        if changes & (Change.CHECKS | Change.DRIVES) and not changes & Change.PROJECT:
            self.inputs.show(s.project, s.findings, s.checks_error)
        if changes & (Change.PROJECT | Change.SEGMENTS | Change.FORECAST):
            self.forecast_panel.summary(s.summary_rows())

    def _show_cached(self, cached: bool) -> None:
        if cached:
            self.forecast_panel.progress(1.0, "forecast loaded from the cache (press f to recompute it)")
        else:
            self.forecast_panel.progress(0.0, "")
            self.forecast_panel.status("no forecast yet: press f (or the button) to run it")

    def show_glance(self, glance: dict) -> None:
        """The Overview as a fresh start draws it (``forecast.start_screen.start_screen``, kept for
        this start), while the project loads (drawn from the model once it has)."""
        self.inputs.show_glance(glance["head"])
        self._show_cached(glance["cached"])
        self.forecast_panel.summary(glance["summary"])
        self.settings_form.show_glance(glance["settings"])

    def show_unopened(self, error: str) -> None:
        """The project shown turned out not to open (its CRS failed PROJ's check after the first screen)."""
        self.inputs.show_error(error)
        self.forecast_panel.progress(0.0, "")
        self.forecast_panel.summary_box.update("")
        self.settings_form.preview.update("")

    # ------------------------------------------------------------------ input checks
    def start_checks(self) -> None:
        self._checks(self.session.project)

    @work(thread=True, exclusive=True, name="checks", exit_on_error=False)
    def _checks(self, project) -> list:
        from geoloc_studio.project.checks import check_project

        return check_project(project)

    def checks_done(self, findings: list) -> None:
        s = self.session
        s.findings, s.checks_error = findings, None
        for f in findings:
            if f.level == "error":
                self.report("error", f"{f.topic}: {f.message}" + (f" (fix: {f.fix})" if f.fix else ""), notify=False)
            elif f.level == "warning":
                self.report("warning", f"{f.topic}: {f.message}", notify=False)
        self.changed(Change.CHECKS)

    def checks_failed(self, text: str, cancelled: bool) -> None:
        # A failing check is shown as a finding, not a crash.
        self.session.findings, self.session.checks_error = [], text
        self.changed(Change.CHECKS)

    # ------------------------------------------------------------------ settings
    @on(SettingsEdited)
    def _settings_edited(self, message: SettingsEdited) -> None:
        message.stop()
        changes = self.session.set_settings(message.settings, message.field)
        if changes:
            self.changed(changes, f"set {message.field} = {getattr(message.settings, message.field)}")

    # ------------------------------------------------------------------ the forecast
    def run_forecast(self, use_cache: bool = False) -> None:
        """Recompute the forecast (``use_cache``: take a cached result made from the same inputs)."""
        s = self.session
        if s.project is None:
            self.notify("open a project first", severity="warning")
            return
        if self._forecast_worker is not None and self._forecast_worker.is_running:
            self.notify("the forecast is already running (escape cancels)", timeout=3)
            return
        self._cancel = threading.Event()
        self.forecast_panel.running(True)
        self.forecast_panel.status("starting the forecast ...")
        self._forecast_t0 = time.perf_counter()
        self._last_progress = ""
        self._elapsed_timer = self.set_interval(0.5, self._tick_elapsed)
        self.report("info", "forecast started")
        self._forecast_worker = self._forecast(s.project_for_forecast(), self._cancel, use_cache)

    def cancel_forecast(self) -> None:
        if self._forecast_worker is not None and self._forecast_worker.is_running:
            self._cancel.set()
            self._forecast_worker.cancel()
            self.forecast_panel.status("cancelling ...")

    @work(thread=True, exclusive=True, name="forecast", exit_on_error=False)
    def _forecast(self, project, cancel: threading.Event, use_cache: bool):
        from geoloc_studio.forecast import run_forecast

        worker = get_current_worker()
        t0 = time.perf_counter()
        last = [0.0]

        def progress(fraction: float, text: str) -> None:
            if worker.is_cancelled:
                cancel.set()
            now = time.perf_counter()
            if now - last[0] > 0.1 or fraction >= 1.0:
                last[0] = now
                self.post_message(ForecastProgress(worker, fraction, text))

        result = run_forecast(project, progress=progress, cancel=cancel, use_cache=use_cache)
        return result, time.perf_counter() - t0

    def _tick_elapsed(self) -> None:
        elapsed = time.perf_counter() - self._forecast_t0
        self.forecast_panel.status(f"{self._last_progress}   elapsed {elapsed:.1f} s")

    def _forecast_stopped(self) -> None:
        if self._elapsed_timer is not None:
            self._elapsed_timer.stop()
            self._elapsed_timer = None
        self.forecast_panel.running(False)

    @on(ForecastProgress)
    def _forecast_progress(self, message: ForecastProgress) -> None:
        # A cancelled thread worker turns CANCELLED at once while its thread runs on to its next
        # cancel check, and what it posted meanwhile lands after forecast_failed reset the bar
        # (the bar at 57 % and "57 % horizon masks" after "forecast cancelled"; issue 15).
        if not posted_by_current(message.worker, self._forecast_worker):
            return
        self._last_progress = f"{message.fraction:.0%} {message.text}"
        elapsed = time.perf_counter() - self._forecast_t0
        self.forecast_panel.progress(message.fraction, f"{self._last_progress}   elapsed {elapsed:.1f} s")

    def forecast_failed(self, text: str, cancelled: bool) -> None:
        self._forecast_stopped()
        self.forecast_panel.bar.update(progress=1.0 if self.session.forecast is not None else 0.0)
        if cancelled:
            self.forecast_panel.status("forecast cancelled; the previous result (if any) is kept", "yellow")
            self.report("warning", "forecast cancelled")
        else:
            self.forecast_panel.status(f"forecast failed: {text}", "bold red")

    def forecast_done(self, outcome) -> None:
        result, elapsed_s = outcome
        self._forecast_stopped()
        for d in self.session.take_forecast(result):
            self.report("warning", d.message)
        self.forecast_panel.progress(1.0, "forecast done (segments updated; manual edits kept; ctrl+z undoes)")
        # What `geoloc-studio forecast` prints under its table (samples under a DSM surface, rays
        # leaving the DSM, stale element sets): in the log, one toast for all of them.
        for w in result.warnings:
            self.report("warning", w, notify=False)
        warned = f"; {len(result.warnings)} warning(s) in the log (7)" if result.warnings else ""
        self.report("done", f"forecast finished in {elapsed_s:.1f} s: {len(result.segments)} segment(s){warned}")
        self.changed(Change.FORECAST | Change.SEGMENTS | Change.CURSOR | Change.SELECTION)
