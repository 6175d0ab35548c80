"""The Textual app: a thin shell over the project model, the forecast and the segment _edits()."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import sys
import threading
import time
import traceback
from pathlib import Path

import numpy as np
from rich.text import Text
from textual import work
from textual.app import App, SystemCommand
from textual.screen import Screen
from textual.widgets import Static, TabbedContent
from textual.worker import Worker, get_current_worker

from geoloc_studio.app.actions import ACTIONS, bindings
from geoloc_studio.app.drawing import MODE_GNSS, MODE_VISUAL, DonutData, RouteLayer, StripData, TrackLayer
from geoloc_studio.app.history import History, Snapshot
from geoloc_studio.app.loader import Samples, StudioData
from geoloc_studio.app.messages import (
    ChecksDone,
    CursorMoved,
    DriveAdded,
    DriveChosen,
    DrivesLoaded,
    DrivesProgress,
    EpochChosen,
    ForecastFailed,
    ForecastFinished,
    ForecastProgress,
    JobChosen,
    JobUpdated,
    JobView,
    ProjectLoaded,
    SegmentChosen,
    SettingsEdited,
)
from geoloc_studio.errors import CancelledError, GeolocError
from geoloc_studio.project.model import TERMINAL_STATUSES

# Tracks drawn this long either side of the time marker (a whole day of tracks hides the mask).
TRACK_HALF_SPAN_S = 3600.0
TERMINAL = TERMINAL_STATUSES
_RANK = {"queued": 0, "running": 1, "done": 2, "failed": 2, "cancelled": 2}
LOG_TAIL_LINES = 14
CONSTELLATION_KEYS = {"gps": "G", "galileo": "E", "glonass": "R", "beidou": "C", "qzss": "J"}


def guarded(method):
    """Show an action's error as a notification and a log entry instead of a traceback."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except GeolocError as exc:
            self.report("error", str(exc))
        except Exception as exc:  # noqa: BLE001 - the UI must survive any bug in an action
            self.report("error", f"{method.__name__.removeprefix('action_')} failed: {exc}", detail=traceback.format_exc())

    return wrapper


class GeolocApp(App):
    """``GeolocApp(path)`` opens the project folder (or ``project.toml``) at ``path``."""

    CSS_PATH = "studio.tcss"
    TITLE = "geoloc-studio"
    BINDINGS = bindings()

    def __init__(self, project_path: str | Path | None = None, *, run_forecast: bool = False, watch_css: bool = False,
                 build_config=None):
        """``run_forecast``: start the forecast right after opening when none is cached (the demo).

        ``build_config``: the ``geoloc_studio.mapping.build.BuildConfig`` of map builds (default settings if None).
        """
        super().__init__(watch_css=watch_css)
        self.build_config = build_config
        self.project_path = Path(project_path) if project_path else None
        self.autorun_forecast = run_forecast
        self.project = None
        self.history: History | None = None
        self.data = StudioData(None, None, None, [])
        self.findings: list | None = None
        self.cursor = 0
        self.epoch = 0
        self.shown = set(CONSTELLATION_KEYS)
        self.whole_window = False
        self.selected_id: str | None = None
        self.ready = threading.Event()  # set once the project's screen is fully drawn (benchmarks, tests)
        self._cancel = threading.Event()
        self._forecast_worker: Worker | None = None
        self._forecast_t0 = 0.0
        self._elapsed_timer = None
        self._sky_cache: tuple[int, tuple] | None = None
        # drives and map builds
        self.drives: list | None = None  # ProjectDrive per project drive, once read
        self.drive_selected: str | None = None
        self.show_track = True
        self.jobs: dict[int, JobView] = {}
        self.job_selected: int | None = None
        self._job_objects: dict[int, object] = {}  # id -> MapJob (owned by the queue's thread)
        self._job_started: dict[int, float] = {}
        self._job_ended: dict[int, float] = {}
        self._job_posted: dict[int, tuple[float, str]] = {}
        self._job_queue = None
        self._job_queue_lock = threading.Lock()
        self._job_timer = None
        self._quit_armed = 0.0

    # ------------------------------------------------------------------ start-up
    async def on_mount(self) -> None:
        from geoloc_studio.app.screens.main import MainScreen

        self.main = MainScreen()
        await self.push_screen(self.main)
        if self.project_path is not None:
            self.open_project(self.project_path)
        else:
            self.report("info", "no project: open one with ctrl+o or create one with ctrl+n")

    def open_project(self, path: Path) -> None:
        self.sub_title = f"opening {path} ..."
        self._open_worker(path)

    @work(thread=True, exclusive=True, group="open")
    def _open_worker(self, path: Path) -> None:
        from geoloc_studio.app.loader import load_studio_data
        from geoloc_studio.project import Project

        try:
            project = Project.load(path)
            data = load_studio_data(project)
        except GeolocError as exc:
            self.call_from_thread(self.report, "error", str(exc))
            self.call_from_thread(setattr, self, "sub_title", "no project")
            return
        except Exception as exc:  # noqa: BLE001 - reported in the log, never a traceback on screen
            self.call_from_thread(self.report, "error", f"opening {path} failed: {exc}", detail=traceback.format_exc())
            return
        self.post_message(ProjectLoaded((project, data)))

    @work(thread=True, exclusive=True, group="checks")
    def _checks_worker(self, project) -> None:
        from geoloc_studio.project.checks import check_project

        try:
            findings = check_project(project)
        except Exception as exc:  # noqa: BLE001 - a failing check is shown as a finding, not a crash
            self.post_message(ChecksDone([], str(exc)))
            return
        self.post_message(ChecksDone(findings))

    def on_project_loaded(self, message: ProjectLoaded) -> None:
        project, data = message.data
        self.project = project
        self.data = data
        for err in data.errors:
            self.report("error", err)
        self.history = History(Snapshot(tuple(project.model.segments), project.model.forecast, "opened"))
        self.cursor = 0
        self.epoch = 0
        self._sky_cache = None
        forecast = data.forecast
        if forecast is not None and not project.model.segments and forecast.segments:
            proposed, _ = _edits().segments_from_result(forecast, [])
            self.history.push(Snapshot(tuple(proposed), self.settings, "segments proposed by the cached forecast"))
            self.report("info", f"{len(proposed)} segment(s) proposed by the cached forecast (not saved yet: ctrl+s)")
        segs = self.segments
        self.selected_id = segs[0].id if segs else None
        self.drives = None
        self.drive_selected = None
        self.main.query_one("#drives-panel").progress(0.0, "reading the drives ...")
        self.main.query_one("#settings").show(self.settings)
        self.main.query_one("#inputs").show(project, None)
        if forecast is not None:
            self.main.query_one("#forecast").status("forecast loaded from the cache (press f to recompute)")
        else:
            self.main.query_one("#forecast").status("no forecast yet: press f (or the button) to run it")
        self.refresh_views()
        self.report("info", f"opened {project.file}")
        self.call_after_refresh(self._first_paint_done, project)

    def _first_paint_done(self, project) -> None:
        self.ready.set()
        # The checks re-read every input: start them once the screen is up, not before.
        self._checks_worker(project)
        self._drives_worker(project)
        if self.autorun_forecast and self.data.forecast is None:
            self.autorun_forecast = False
            self.report("info", "no cached forecast: running it now (escape cancels)")
            self.action_run_forecast()

    def on_checks_done(self, message: ChecksDone) -> None:
        self.findings = message.problems
        if self.project is not None:
            self.main.query_one("#inputs").show(self.project, message.problems, message.error)
        for f in message.problems:
            if f.level == "error":
                self.report("error", f"{f.topic}: {f.message}" + (f" (fix: {f.fix})" if f.fix else ""), notify=False)
            elif f.level == "warning":
                self.report("warning", f"{f.topic}: {f.message}", notify=False)

    # ------------------------------------------------------------------ state
    @property
    def segments(self) -> list:
        return list(self.history.current.segments) if self.history else []

    @property
    def settings(self):
        return self.history.current.settings if self.history else None

    @property
    def samples(self) -> Samples | None:
        return self.data.samples

    @property
    def cursor_m(self) -> float:
        s = self.samples
        return float(s.chainage_m[self.cursor]) if s is not None and len(s.chainage_m) else 0.0

    def selected_segment(self):
        for s in self.segments:
            if s.id == self.selected_id:
                return s
        return None

    def segment_at_cursor(self):
        c = self.cursor_m
        for s in self.segments:
            if s.start_m <= c <= s.end_m:
                return s
        return None

    def report(self, level: str, text: str, *, detail: str = "", notify: bool = True) -> None:
        """Log a message (and the full detail); errors and warnings also pop up as notifications."""
        log = self.main.query_one("#log-panel")
        log.add(level, text)
        if detail:
            log.add("detail", detail)
        if notify and level in ("error", "warning"):
            self.notify(text, severity="error" if level == "error" else "warning", timeout=8)
        elif notify and level == "done":
            self.notify(text, timeout=4)

    # ------------------------------------------------------------------ drawing
    def refresh_views(self) -> None:
        """Push the current state into every widget (after an edit, a load or a forecast)."""
        s = self.samples
        forecast = self.data.forecast
        segs = self.segments
        m = self.main.query_one("#map")
        if s is not None:
            modes = _sample_modes(s.chainage_m, segs, forecast)
            labels = [
                ((x.start_m + x.end_m) / 2, x.id, MODE_VISUAL if x.mode == "visual" else MODE_GNSS) for x in segs
            ]
            m.set_layers(self.data.raster, RouteLayer(s.x_m, s.y_m, s.chainage_m, modes, self.cursor, labels))
        else:
            m.set_layers(self.data.raster, None)
        m.set_track(self._track_layer())
        strip = self._strip_data()
        for sid in ("#strip", "#segments-strip"):
            self.main.query_one(sid).set_data(strip)
        self._refresh_table()
        self._refresh_sky()
        self._refresh_summary()
        self._refresh_drives()
        self._refresh_status()

    def _strip_data(self) -> StripData | None:
        f = self.data.forecast
        if f is None or self.settings is None:
            return None
        ordered = sorted(self.segments, key=lambda x: x.start_m)
        segs = [(x.start_m, x.end_m, x.mode) for x in ordered]
        ids = [x.id for x in ordered]
        return StripData(
            f.chainage_m, np.asarray(f.min_usable), np.asarray(f.mean_usable),
            int(self.settings.min_satellites), segs, self.cursor_m,
            ids.index(self.selected_id) if self.selected_id in ids else None,
        )

    def _segment_availability(self, seg) -> float | None:
        f = self.data.forecast
        return None if f is None else f.worst_availability(seg.start_m, seg.end_m)

    def _refresh_table(self) -> None:
        rows = [
            (x.id, x.start_m, x.end_m, x.mode, x.source, self._segment_availability(x), x.note)
            for x in sorted(self.segments, key=lambda x: x.start_m)
        ]
        self.main.query_one("#table").show(rows, self.selected_id)
        sel = self.selected_segment()
        where = f"selected {sel.id} ({sel.start_m:.0f}-{sel.end_m:.0f} m, {sel.mode})" if sel else "no segment selected"
        self.main.query_one("#segments-help", Static).update(
            f"[bold]{where}[/]   cursor at {self.cursor_m:.1f} m   "
            "[dim]a add  x split  m merge with next  [ ] move start/end to cursor  "
            "del delete  t toggle mode  e note  b build map  ctrl+z/ctrl+y undo/redo  enter go to[/]"
        )

    def _sky_tracks(self):
        f = self.data.forecast
        if f is None:
            return None
        if self._sky_cache is None or self._sky_cache[0] != self.cursor:
            self._sky_cache = (self.cursor, f.sky_tracks(self.cursor))
        return self._sky_cache[1]

    def _refresh_sky(self) -> None:
        f = self.data.forecast
        tracks = self._sky_tracks()
        if f is None or tracks is None:
            for d in ("#donut", "#mini-donut"):
                self.main.query_one(d).set_data(None)
            self.main.query_one("#scrubber").set_data(None, None, 0)
            self._refresh_info()
            return
        az, el, usable = tracks
        self.epoch = int(np.clip(self.epoch, 0, f.n_epochs - 1))
        span = None
        if not self.whole_window:
            step_s = max(float(self.settings.step_s), 1.0)
            half = max(int(round(TRACK_HALF_SPAN_S / step_s)), 1)
            span = (self.epoch - half, self.epoch + half + 1)
        data = DonutData(
            f.azimuths_deg, f.horizon_deg[self.cursor], az, el, usable,
            [str(n) for n in f.sat_name], [str(c) for c in f.sat_constellation],
            self.epoch, frozenset(self.shown), float(self.settings.elevation_cutoff_deg), span,
        )
        self.main.query_one("#donut").set_data(data)
        self.main.query_one("#mini-donut").set_data(dataclasses.replace(data, labels=False))
        self.main.query_one("#scrubber").set_data(f.times_utc, self._fix(self.cursor), self.epoch)
        self._refresh_info()

    def _fix(self, i: int) -> np.ndarray:
        """Epochs with a fix at sample ``i``, by the rule behind the forecast's availability."""
        from geoloc_studio.forecast.visibility import fix_mask

        f = self.data.forecast
        return fix_mask(f.usable[i], f.pdop[i], self.settings.min_satellites, self.settings.max_pdop)

    def _refresh_info(self) -> None:
        s = self.samples
        if s is None:
            return
        f = self.data.forecast
        i = self.cursor
        seg = self.segment_at_cursor()
        lines = [
            f"[bold]cursor[/] {self.cursor_m:.1f} m  (sample {i + 1} of {len(s.chainage_m)})",
            f"E {s.x_m[i]:.1f}  N {s.y_m[i]:.1f}",
            (f"in [bold {'red' if seg.mode == 'visual' else 'green'}]{seg.id}[/] {seg.mode} ({seg.source}) "
             f"{seg.start_m:.0f}-{seg.end_m:.0f} m") if seg else "not in a segment",
        ]
        if f is not None:
            t = str(f.times_utc[self.epoch].astype("datetime64[m]")).replace("T", " ")
            lines += [
                f"availability {f.availability[i]:.0%}   usable worst {int(f.min_usable[i])} / mean {float(f.mean_usable[i]):.1f}",
                f"sky-view factor {float(f.sky_view_factor[i]):.2f}" + ("   [yellow]DSM incomplete here[/]" if bool(f.unknown[i]) else ""),
                f"[bold]{t} UTC[/]  usable {int(f.usable[i, self.epoch])}  PDOP {_dop(f.pdop[i, self.epoch])}",
            ]
        else:
            lines.append("[dim]no forecast yet: press f[/]")
        self.main.query_one("#route-info", Static).update("\n".join(lines))
        self._refresh_sky_info()

    def _refresh_sky_info(self) -> None:
        f = self.data.forecast
        s = self.samples
        tracks = self._sky_tracks()
        toggles = "\n".join(
            f"  [bold]{k}[/] [{'green' if c in self.shown else 'dim'}]{'■ shown ' if c in self.shown else '□ hidden'}[/] {c}"
            for c, k in CONSTELLATION_KEYS.items()
        )
        span = "the whole time window" if self.whole_window else f"±{TRACK_HALF_SPAN_S / 3600:g} h around the marker"
        self.main.query_one("#sky-toggles", Static).update(
            f"\n[bold]constellations[/] (press the letter):\n{toggles}\n\ntracks: {span} [dim](w toggles)[/]"
        )
        if f is None or s is None or tracks is None:
            self.main.query_one("#sky-info", Static).update("[dim]no forecast yet: press f to run it[/]")
            return
        az, el, usable = tracks
        i, e = self.cursor, self.epoch
        cutoff = float(self.settings.elevation_cutoff_deg)
        const = np.asarray(f.sat_constellation).astype(str)
        t = str(f.times_utc[e].astype("datetime64[m]")).replace("T", " ")
        lines = [
            f"[bold]sample {i + 1}[/] at {self.cursor_m:.1f} m",
            f"[bold]{t} UTC[/]  (epoch {e + 1} of {f.n_epochs})",
            "",
            "constellation   usable  blocked",
        ]
        for c in CONSTELLATION_KEYS:
            sel = const == c
            if not sel.any():
                continue
            above = sel & (el[:, e] > cutoff)
            n_use = int((usable[:, e] & sel).sum())
            lines.append(f"{c:<14} {n_use:>7d}  {int(above.sum()) - n_use:>7d}")
        n_use = int(f.usable[i, e])
        fix = bool(self._fix(i)[e])
        lines += [
            f"{'all selected':<14} {n_use:>7d}",
            "",
            f"PDOP {_dop(f.pdop[i, e])}  HDOP {_dop(f.hdop[i, e])}  VDOP {_dop(f.vdop[i, e])}",
            "[bold green]fix: GNSS usable now[/]" if fix else "[bold red]no fix now[/]",
            f"availability over the window {f.availability[i]:.0%}",
            f"sky-view factor {float(f.sky_view_factor[i]):.2f}",
        ]
        self.main.query_one("#sky-info", Static).update("\n".join(lines))

    def _summary_rows(self) -> list[tuple[str, str]] | None:
        f = self.data.forecast
        s = self.samples
        if s is None:
            return None
        length = float(s.chainage_m[-1]) if len(s.chainage_m) else 0.0
        visual = [x for x in self.segments if x.mode == "visual"]
        denied = sum(x.end_m - x.start_m for x in visual)
        rows = [
            ("route length", f"{length:,.0f} m"),
            ("visual (GNSS-denied) length", f"{denied:,.0f} m  ({denied / length:.1%} of the route)" if length else "-"),
            ("segments", f"{len(self.segments)} ({len(visual)} visual)"),
            ("predicted map-pack storage", _edits().storage_text(denied, self.project.model.map_builds if self.project else ())),
        ]
        if f is not None:
            rows.append(("forecast", f"{f.n_samples} samples x {f.n_epochs} epochs, {len(f.sat_name)} satellites"))
            if self._forecast_outdated():
                rows.append(("out of date", "the settings changed since this forecast: press f to re-run it"))
            for w in f.warnings:
                rows.append(("warning", w))
        return rows

    def _forecast_outdated(self) -> bool:
        f = self.data.forecast
        return f is not None and self.settings is not None and f.outdated_for(self.settings)

    def _refresh_summary(self) -> None:
        self.main.query_one("#forecast").summary(self._summary_rows())

    def _refresh_status(self) -> None:
        if self.project is None:
            self.main.query_one("#status", Static).update("no project open")
            return
        dirty = self.history is not None and self.history.dirty
        self.sub_title = f"{self.project.model.name}{'  ● unsaved' if dirty else ''}"
        mark = Text("● unsaved changes (ctrl+s saves)", style="bold yellow") if dirty else Text("saved", style="green")
        sel = self.selected_segment()
        status = Text.assemble(
            (self.project.model.name, "bold"), "  ", mark,
            f"   cursor {self.cursor_m:.1f} m",
            f"   selected {sel.id}" if sel else "",
        )
        self.main.query_one("#status", Static).update(status)

    def _select(self, segment_id: str | None) -> None:
        self.selected_id = segment_id
        self._refresh_table()
        strip = self._strip_data()
        for sid in ("#strip", "#segments-strip"):
            self.main.query_one(sid).set_data(strip)

    def _cursor_changed(self) -> None:
        """Cheap update path for cursor moves: no table rebuild, only what depends on the cursor."""
        self.main.query_one("#map").set_cursor(self.cursor)
        for sid in ("#strip", "#segments-strip"):
            self.main.query_one(sid).set_cursor(self.cursor_m)
        seg = self.segment_at_cursor()
        if seg is not None and seg.id != self.selected_id:
            self._select(seg.id)
        self._refresh_sky()
        self._refresh_status()

    # ------------------------------------------------------------------ messages from widgets
    def on_cursor_moved(self, message: CursorMoved) -> None:
        self.cursor = message.index
        self._cursor_changed()

    def on_epoch_chosen(self, message: EpochChosen) -> None:
        self.epoch = message.index
        self._refresh_sky()

    def on_segment_chosen(self, message: SegmentChosen) -> None:
        if not self.main.is_attached:
            return  # a late highlight while the app shuts down
        if message.segment_id != self.selected_id:
            self._select(message.segment_id)
            self._refresh_status()
        if message.goto:
            self.action_goto_selected()

    def on_settings_edited(self, message: SettingsEdited) -> None:
        if self.history is None or message.settings == self.settings:
            return
        self.history.push(Snapshot(self.history.current.segments, message.settings, f"set {message.field}"))
        self.report("info", f"set {message.field} = {getattr(message.settings, message.field)}")
        self.refresh_views()

    # ------------------------------------------------------------------ actions: views
    # The widget that takes the keys on each tab (so arrows move the cursor, not the tabs).
    TAB_FOCUS = {"route": "#map", "sky": "#donut", "segments": "#table", "drives": "#drives-table",
                 "jobs": "#jobs-table", "log": "#log-panel"}

    def action_show_tab(self, tab: str) -> None:
        self.main.query_one("#tabs", TabbedContent).active = tab

    def on_tabbed_content_tab_activated(self, event: TabbedContent.TabActivated) -> None:
        target = self.TAB_FOCUS.get(event.pane.id or "")
        if target:
            self.main.query_one(target).focus()
        else:
            self.set_focus(None)

    def action_help(self) -> None:
        from geoloc_studio.app.screens.help import HelpScreen

        self.push_screen(HelpScreen())

    # ------------------------------------------------------------------ actions: cursor
    def action_step(self, n: int) -> None:
        s = self.samples
        if s is None or not len(s.chainage_m):
            return
        self.cursor = int(np.clip(self.cursor + n, 0, len(s.chainage_m) - 1))
        self._cursor_changed()

    def action_step_to(self, where: str) -> None:
        s = self.samples
        if s is None:
            return
        self.cursor = 0 if where == "start" else len(s.chainage_m) - 1
        self._cursor_changed()

    def action_jump_segment(self, direction: int) -> None:
        s = self.samples
        segs = sorted(self.segments, key=lambda x: x.start_m)
        if s is None or not segs:
            self.notify("no segments", timeout=3)
            return
        c = self.cursor_m
        if direction > 0:
            ahead = [x for x in segs if x.start_m > c + 1e-6]
            target = ahead[0] if ahead else segs[0]
        else:
            cur = self.segment_at_cursor()
            behind = [x for x in segs if x.start_m < (cur.start_m if cur else c) - 1e-6]
            target = behind[-1] if behind else segs[-1]
        self.cursor = self._first_sample_in(target)
        self._select(target.id)
        self._cursor_changed()

    def action_goto_selected(self) -> None:
        seg = self.selected_segment()
        s = self.samples
        if seg is not None and s is not None:
            self.cursor = self._first_sample_in(seg)
            self._cursor_changed()

    def _first_sample_in(self, seg) -> int:
        """The first sample inside ``seg`` (so that split and the info panel see it)."""
        ch = self.samples.chainage_m
        i = int(np.searchsorted(ch, seg.start_m - 1e-9))
        if i >= len(ch) or ch[i] > seg.end_m:
            i = int(np.argmin(np.abs(ch - seg.start_m)))
        return min(i, len(ch) - 1)

    # ------------------------------------------------------------------ actions: map
    def action_zoom(self, factor: float) -> None:
        self.main.query_one("#map").zoom(factor)

    def action_pan(self, dx: int, dy: int) -> None:
        self.main.query_one("#map").pan(dx, dy)

    def action_fit_map(self) -> None:
        self.main.query_one("#map").fit()

    def action_centre_map(self) -> None:
        self.main.query_one("#map").centre_on_cursor()

    # ------------------------------------------------------------------ actions: sky
    def action_epoch(self, n: int) -> None:
        f = self.data.forecast
        if f is None:
            return
        self.epoch = int(np.clip(self.epoch + n, 0, f.n_epochs - 1))
        self._refresh_sky()

    def action_toggle_window(self) -> None:
        self.whole_window = not self.whole_window
        self._refresh_sky()

    def action_toggle_constellation(self, name: str) -> None:
        self.shown ^= {name}
        self._refresh_sky()

    @guarded
    def action_export_sky(self) -> None:
        from geoloc_studio.app.drawing import short_label
        from geoloc_studio.forecast.skyplot import SkyTrack, skyplot_png, skyplot_svg
        from geoloc_studio.fsutil import atomic_write_bytes, atomic_write_text

        f = self.data.forecast
        tracks = self._sky_tracks()
        if f is None or tracks is None or self.project is None:
            self.notify("run the forecast first (f)", severity="warning")
            return
        az, el, usable = tracks
        names = [str(n) for n in f.sat_name]
        consts = [str(c) for c in f.sat_constellation]
        sky = [
            SkyTrack(short_label(names[k], consts[k]), consts[k], az[k], el[k], usable[k])
            for k in range(az.shape[0]) if consts[k] in self.shown
        ]
        t0 = str(f.times_utc[0].astype("datetime64[m]")).replace("T", " ")
        t1 = str(f.times_utc[-1].astype("datetime64[m]")).replace("T", " ")
        te = str(f.times_utc[self.epoch].astype("datetime64[m]")).replace("T", " ")
        title = f"{self.project.model.name}: sample at {self.cursor_m:.0f} m"
        subtitle = f"tracks {t0} to {t1} UTC, markers at {te} UTC"
        kwargs = dict(marker_index=self.epoch, cutoff_deg=float(self.settings.elevation_cutoff_deg), title=title)
        out = self.project.root / "exports"
        stem = out / f"sky_{self.cursor_m:06.0f}m_epoch{self.epoch:03d}"
        atomic_write_text(stem.with_suffix(".svg"), skyplot_svg(f.azimuths_deg, f.horizon_deg[self.cursor], sky, subtitle=subtitle, **kwargs))
        atomic_write_bytes(stem.with_suffix(".png"), skyplot_png(f.azimuths_deg, f.horizon_deg[self.cursor], sky, **kwargs))
        self.report("done", f"exported {self.project.relative(stem.with_suffix('.svg'))} and .png")

    # ------------------------------------------------------------------ actions: forecast
    def action_run_forecast(self) -> None:
        if self.project is None:
            self.notify("open a project first", severity="warning")
            return
        if self._forecast_worker is not None and self._forecast_worker.is_running:
            self.notify("the forecast is already running (escape cancels)", timeout=3)
            return
        self._cancel = threading.Event()
        panel = self.main.query_one("#forecast")
        panel.running(True)
        panel.status("starting the forecast ...")
        self._forecast_t0 = time.perf_counter()
        self._elapsed_timer = self.set_interval(0.5, self._tick_elapsed)
        self.report("info", "forecast started")
        self._forecast_worker = self._forecast(self._project_for_forecast(), self._cancel)

    def _project_for_forecast(self):
        """The project as edited (unsaved settings and segments included), without saving it."""
        from geoloc_studio.project import Project

        model = self.project.model.model_copy(update={"forecast": self.settings, "segments": self.segments})
        return Project(self.project.root, model, self.project._document)

    def _tick_elapsed(self) -> None:
        elapsed = time.perf_counter() - self._forecast_t0
        self.main.query_one("#forecast").query_one("#forecast-status").update(f"{self._last_progress}   elapsed {elapsed:.1f} s")

    _last_progress = ""

    @work(thread=True, exclusive=True, group="forecast")
    def _forecast(self, project, cancel: threading.Event) -> None:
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
                self.post_message(ForecastProgress(fraction, text))

        try:
            result = run_forecast(project, progress=progress, cancel=cancel)
        except CancelledError:
            self.post_message(ForecastFailed("cancelled", cancelled=True))
            return
        except GeolocError as exc:
            self.post_message(ForecastFailed(str(exc)))
            return
        except Exception:  # noqa: BLE001 - shown in the log, never as a traceback on screen
            self.post_message(ForecastFailed(traceback.format_exc()))
            return
        self.post_message(ForecastFinished(result, time.perf_counter() - t0))

    def action_cancel_forecast(self) -> None:
        if self._forecast_worker is not None and self._forecast_worker.is_running:
            self._cancel.set()
            self._forecast_worker.cancel()
            self.main.query_one("#forecast").status("cancelling ...")

    def _forecast_stopped(self) -> None:
        if self._elapsed_timer is not None:
            self._elapsed_timer.stop()
            self._elapsed_timer = None
        self.main.query_one("#forecast").running(False)

    def on_forecast_progress(self, message: ForecastProgress) -> None:
        self._last_progress = f"{message.fraction:.0%} {message.text}"
        elapsed = time.perf_counter() - self._forecast_t0
        self.main.query_one("#forecast").progress(message.fraction, f"{self._last_progress}   elapsed {elapsed:.1f} s")

    def on_forecast_failed(self, message: ForecastFailed) -> None:
        self._forecast_stopped()
        panel = self.main.query_one("#forecast")
        if message.cancelled:
            panel.status("forecast cancelled; the previous result (if any) is kept", "yellow")
            self.report("warning", "forecast cancelled")
        else:
            first = message.error.strip().splitlines()[-1] if message.error.strip() else "unknown error"
            panel.status(f"forecast failed: {first}", "bold red")
            self.report("error", f"forecast failed: {first}", detail=message.error if "\n" in message.error else "")

    def on_forecast_finished(self, message: ForecastFinished) -> None:
        self._forecast_stopped()
        result = message.result
        self.data.forecast = result
        self.data.samples = Samples(result.chainage_m, result.x_m, result.y_m)
        self._sky_cache = None
        self.cursor = int(np.clip(self.cursor, 0, result.n_samples - 1))
        new_segments, disagreements = _edits().segments_from_result(result, self.segments)
        if self.history is not None and tuple(new_segments) != self.history.current.segments:
            self.history.push(Snapshot(tuple(new_segments), self.settings, "forecast"))
        for d in disagreements:
            self.report("warning", d.message)
        self.main.query_one("#forecast").progress(1.0, "forecast done (segments updated; manual edits kept; ctrl+z undoes)")
        self.report("done", f"forecast finished in {message.elapsed_s:.1f} s: {len(result.segments)} segment(s)")
        self.refresh_views()

    # ------------------------------------------------------------------ actions: segments
    def _edit(self, label: str, new_segments: list, select: str | None = None) -> None:
        if self.history is None:
            return
        self.history.push(Snapshot(tuple(new_segments), self.settings, label))
        if select is not None:
            self.selected_id = select
        elif self.selected_segment() is None:
            self.selected_id = None
        self.report("info", label)
        self.refresh_views()

    def _need_selected(self):
        seg = self.selected_segment()
        if seg is None:
            self.notify("no segment selected: move the cursor into one, or pick it in the table", severity="warning", timeout=4)
        return seg

    @guarded
    def action_add_segment(self) -> None:
        if self.samples is None:
            return
        new, seg_id = _edits().add_at(self.segments, self.cursor_m, self.settings, float(self.samples.chainage_m[-1]))
        self._edit(f"added {seg_id} at {self.cursor_m:.0f} m", new, seg_id)

    @guarded
    def action_split_segment(self) -> None:
        seg = self.segment_at_cursor()
        if seg is None:
            self.notify("the cursor is not inside a segment", severity="warning", timeout=4)
            return
        new, new_id = _edits().split_at(self.segments, seg.id, self.cursor_m)
        self._edit(f"split {seg.id} at {self.cursor_m:.0f} m into {seg.id} and {new_id}", new, seg.id)

    @guarded
    def action_merge_segment(self) -> None:
        seg = self._need_selected()
        if seg is None:
            return
        new, merged = _edits().merge_next(self.segments, seg.id)
        self._edit(f"merged {merged} into {seg.id}", new, seg.id)

    @guarded
    def action_move_end(self, which: str) -> None:
        seg = self._need_selected()
        if seg is None:
            return
        new = _edits().move_end(self.segments, seg.id, which, self.cursor_m)
        self._edit(f"moved the {which} of {seg.id} to {self.cursor_m:.0f} m", new, seg.id)

    @guarded
    def action_delete_segment(self) -> None:
        seg = self._need_selected()
        if seg is None:
            return
        new = _edits().delete(self.segments, seg.id)
        self._edit(f"deleted {seg.id}", new)

    @guarded
    def action_toggle_mode(self) -> None:
        seg = self._need_selected()
        if seg is None:
            return
        mode = "gnss" if seg.mode == "visual" else "visual"
        self._edit(f"{seg.id} mode -> {mode}", _edits().set_mode(self.segments, seg.id, mode), seg.id)

    def action_edit_note(self) -> None:
        from geoloc_studio.app.screens.prompt import PromptScreen

        seg = self._need_selected()
        if seg is None:
            return

        def done(text: str | None) -> None:
            if text is not None and text != seg.note:
                self._set_note(seg.id, text)

        self.push_screen(PromptScreen(f"Note for {seg.id} ({seg.start_m:.0f}-{seg.end_m:.0f} m)", seg.note), done)

    @guarded
    def _set_note(self, seg_id: str, text: str) -> None:
        self._edit(f"note of {seg_id} edited", _edits().set_note(self.segments, seg_id, text), seg_id)

    def action_undo(self) -> None:
        if self.history is None or not self.history.can_undo:
            self.notify("nothing to undo", timeout=2)
            return
        undone = self.history.undo()
        self._after_history(f"undid: {undone.label}")

    def action_redo(self) -> None:
        if self.history is None or not self.history.can_redo:
            self.notify("nothing to redo", timeout=2)
            return
        redone = self.history.redo()
        self._after_history(f"redid: {redone.label}")

    def _after_history(self, text: str) -> None:
        self.main.query_one("#settings").show(self.settings)
        if self.selected_segment() is None:
            seg = self.segment_at_cursor()
            self.selected_id = seg.id if seg else None
        self.report("info", text)
        self.refresh_views()

    # ------------------------------------------------------------------ actions: project
    @guarded
    def action_save(self) -> bool:
        if self.project is None or self.history is None:
            return False
        segments, settings = list(self.segments), self.settings

        def edits(model) -> None:
            model.segments = segments
            model.forecast = settings

        self._write_project(edits)
        self.history.mark_saved()
        self.report("done", f"saved {self.project.file}")
        self._refresh_status()
        return True

    async def action_quit(self) -> None:
        from geoloc_studio.app.screens.confirm import QuitScreen

        active = self._active_jobs()
        if active and time.monotonic() - self._quit_armed > 5.0:
            self._quit_armed = time.monotonic()
            self.notify(f"{len(active)} map build(s) queued or running: press q again to cancel them and quit",
                        severity="warning", timeout=5)
            return
        for job in active:
            job.cancel()
        if self.history is None or not self.history.dirty:
            self.exit()
            return

        def chosen(choice: str) -> None:
            if choice == "save":
                if self.action_save():
                    self.exit()
            elif choice == "discard":
                self.exit()

        where = f"{self.project.root.name}/{self.project.file.name}"
        self.push_screen(QuitScreen(f"{where} has unsaved edits (the last one: {self.history.current.label})."), chosen)

    def action_open_project(self) -> None:
        from geoloc_studio.app.screens.prompt import PromptScreen

        if self._active_jobs():
            self.notify("map builds are running for this project: wait for them or cancel them (ctrl+x)", severity="warning")
            return
        if self.history is not None and self.history.dirty:
            self.notify("save (ctrl+s) or undo your changes before opening another project", severity="warning")
            return

        def done(path: str | None) -> None:
            if path:
                self.open_project(Path(path).expanduser())

        self.push_screen(PromptScreen("Open project: folder or project.toml", str(self.project.root) if self.project else ""), done)

    def action_new_project(self) -> None:
        from geoloc_studio.app.screens.new_project import NewProjectScreen

        if self.history is not None and self.history.dirty:
            self.notify("save (ctrl+s) or undo your changes before creating another project", severity="warning")
            return

        def done(values: dict | None) -> None:
            if values:
                self._create_project(values)

        self.push_screen(NewProjectScreen(), done)

    @guarded
    def _create_project(self, values: dict) -> None:
        from geoloc_studio.project.create import create_project

        project = create_project(values["folder"], values["route"], values["dsm"], values["tle"])
        self.report("done", f"created {project.file}")
        self.open_project(project.root)

    # ------------------------------------------------------------------ the project file
    def _write_project(self, change) -> None:
        """Apply ``change(model)`` to the project model and save it, as one step.

        Map build jobs write ``map_builds`` into project.toml themselves (from their thread). So
        the save holds the jobs' file lock and takes ``map_builds`` from the file first: a save
        never writes stale build rows, and a job never interleaves with it.
        """
        model = self.project.model
        previous = (model.segments, model.forecast, model.inputs.drives, model.map_builds)
        with self._project_file_lock():
            try:
                builds = self._map_builds_on_disk()
                if builds is not None:
                    model.map_builds = builds
                change(model)
                self.project.save()
            except Exception:
                model.segments, model.forecast, model.inputs.drives, model.map_builds = previous
                raise

    def _project_file_lock(self):
        # No job has run in this process unless the jobs module is loaded: nothing to wait for then.
        jobs = sys.modules.get("geoloc_studio.mapping.jobs")
        return jobs.project_file_lock() if jobs is not None else contextlib.nullcontext()

    def _map_builds_on_disk(self) -> list | None:
        """``map_builds`` as project.toml holds them now (None if the file cannot be read)."""
        from geoloc_studio.project import Project

        try:
            return list(Project.load(self.project.root).model.map_builds)
        except GeolocError:
            return None

    # ------------------------------------------------------------------ drives
    @work(thread=True, exclusive=True, group="drives")
    def _drives_worker(self, project, select: str | None = None) -> None:
        from geoloc_studio.drives.project_drives import inspect_project_drives

        last = [0.0]

        def progress(fraction: float, text: str) -> None:
            now = time.perf_counter()
            if now - last[0] > 0.1 or fraction >= 1.0:
                last[0] = now
                self.post_message(DrivesProgress(fraction, text))

        try:
            drives = inspect_project_drives(project, progress=progress)
        except GeolocError as exc:
            self.post_message(DrivesLoaded([], str(exc)))
            return
        except Exception:  # noqa: BLE001 - shown in the log, never as a traceback on screen
            self.post_message(DrivesLoaded([], traceback.format_exc()))
            return
        self.post_message(DrivesLoaded(drives, select=select))

    def on_drives_progress(self, message: DrivesProgress) -> None:
        self.main.query_one("#drives-panel").progress(message.fraction, message.text)

    def on_drives_loaded(self, message: DrivesLoaded) -> None:
        panel = self.main.query_one("#drives-panel")
        if message.error:
            first = message.error.strip().splitlines()[-1]
            panel.progress(None, f"reading the drives failed: {first}", "bold red")
            self.report("error", f"reading the drives failed: {first}", detail=message.error if "\n" in message.error else "")
            self.drives = []
        else:
            self.drives = message.drives
            n_bad = sum(d.info is None for d in self.drives)
            panel.progress(None, f"{n_bad} of {len(self.drives)} drive(s) missing or unreadable" if n_bad else "", "yellow")
            for d in self.drives:
                if d.error:
                    self.report("warning", f"drive {d.name}: {d.error}", notify=False)
        readable = [d.name for d in self.drives if d.info is not None]
        if message.select in readable:
            self.drive_selected = message.select
        elif self.drive_selected not in readable:
            self.drive_selected = readable[0] if readable else None
        self._refresh_drives()
        self.main.query_one("#map").set_track(self._track_layer())

    def _drive(self, name: str | None):
        return next((d for d in self.drives or [] if d.name == name), None)

    def _track_layer(self) -> TrackLayer | None:
        d = self._drive(self.drive_selected)
        if not self.show_track or d is None or d.fix_x_m is None:
            return None
        return TrackLayer(d.fix_x_m, d.fix_y_m, d.fix_status)

    def _coverage(self, segments) -> list:
        from geoloc_studio.drives.project_drives import segment_coverage

        return segment_coverage(self.drives or [], segments, float(self.settings.margin_m))

    def _refresh_drives(self) -> None:
        if self.project is None:
            return
        panel = self.main.query_one("#drives-panel")
        if self.drives is None:
            return  # still reading; the progress line says so
        problems = [(d.name, d.error) for d in self.drives if d.error]
        panel.show(self.drives, self.drive_selected, problems, self.show_track)
        segs = sorted(self.segments, key=lambda x: x.start_m)
        names = [d.name for d in self.drives if d.info is not None]
        cells: dict[str, dict] = {x.id: {} for x in segs}
        for r in self._coverage(segs):
            cells[r.segment_id][r.drive] = (r.frames, r.covered_share)
        rows = [(x.id, x.start_m, x.end_m, x.mode, cells[x.id], self._build_text(x.id)) for x in segs]
        panel.coverage(names, rows, float(self.settings.margin_m))

    def _build_text(self, segment_id: str) -> Text:
        active = [j for j in self.jobs.values() if j.segment_id == segment_id and j.status not in TERMINAL]
        if active:
            j = active[-1]
            return Text(f"{j.status} ← {j.drive} (Jobs tab)", style="bold yellow")
        rows = [b for b in self.project.model.map_builds if b.segment_id == segment_id]
        if not rows:
            return Text("-", style="dim")
        b = rows[-1]
        style = {"done": "bold green", "failed": "bold red"}.get(b.status, "yellow")
        return Text(f"{b.status} ← {b.drive}" + (f" ({b.map_pack})" if b.map_pack else ""), style=style)

    def on_drive_chosen(self, message: DriveChosen) -> None:
        if message.name == self.drive_selected:
            return
        self.drive_selected = message.name
        self.main.query_one("#map").set_track(self._track_layer())
        d = self._drive(message.name)
        if d is not None and d.info is None:
            self.notify(f"drive {d.name}: {d.error}", severity="warning", timeout=6)

    def action_toggle_track(self) -> None:
        self.show_track = not self.show_track
        if self.show_track and self._track_layer() is None:
            self.notify("no readable drive selected: pick one on the Drives tab (5)", severity="warning", timeout=4)
        self.main.query_one("#map").set_track(self._track_layer())
        self._refresh_drives()

    def add_drive(self, path: str, name: str | None = None) -> None:
        """Read the MCAP file at ``path`` and record it in the project (as ``geoloc-studio drive add``)."""
        if self.project is None:
            self.notify("open a project first", severity="warning")
            return
        self.main.query_one("#drives-panel").progress(0.0, f"reading {path} ...")
        self._add_drive_worker(self.project, path, name)

    @work(thread=True, exclusive=True, group="drive-add")
    def _add_drive_worker(self, project, path: str, name: str | None) -> None:
        from geoloc_studio.drives.project_drives import add_drive
        from geoloc_studio.project import Project

        # A copy to register on: the live model belongs to the UI thread, which applies the entry.
        scratch = Project(project.root, project.model.model_copy(deep=True))
        try:
            entry, info = add_drive(scratch, Path(path) if Path(path).is_absolute() else project.root / path, name)
        except GeolocError as exc:
            self.call_from_thread(self._drive_add_failed, str(exc))
            return
        except Exception as exc:  # noqa: BLE001 - shown in the log, never as a traceback on screen
            self.call_from_thread(self._drive_add_failed, f"cannot read {path}: {exc}", traceback.format_exc())
            return
        self.post_message(DriveAdded(entry, info))

    def _drive_add_failed(self, text: str, detail: str = "") -> None:
        self.main.query_one("#drives-panel").progress(None, f"drive add failed: {text}", "bold red")
        self.report("error", f"drive add: {text}", detail=detail)

    @guarded
    def on_drive_added(self, message: DriveAdded) -> None:
        entry, info = message.entry, message.info

        def register(model) -> None:
            model.inputs.drives = [d for d in model.inputs.drives if d.name != entry.name] + [entry]

        self._write_project(register)
        self.main.query_one("#drives-panel").clear_add()
        self.main.query_one("#drives-table").focus()  # give the app's keys back from the path field
        self.main.query_one("#inputs").show(self.project, self.findings)
        warn = f"; {len(info.warnings)} warning(s) in the log" if info.warnings else ""
        self.report("done", f"added drive {entry.name} ({entry.path}): {info.image['decodable']} frames, "
                            f"{info.gnss['count']} GNSS fixes; saved {self.project.file.name}{warn}")
        for w in info.warnings:
            self.report("warning", f"drive {entry.name}: {w}", notify=False)
        self._drives_worker(self.project, select=entry.name)

    # ------------------------------------------------------------------ map builds
    def _active_jobs(self) -> list:
        return [j for j in self._job_objects.values() if not j.finished.is_set()]

    @guarded
    def action_build_map(self) -> None:
        from geoloc_studio.app.screens.build import BuildScreen
        from geoloc_studio.drives.project_drives import best_drive_for

        if self.project is None:
            self.notify("open a project first", severity="warning")
            return
        seg = self._need_selected()
        if seg is None:
            return
        if seg.mode != "visual":
            self.notify(f"{seg.id} is a GNSS segment: only visual segments get a map (t toggles the mode)",
                        severity="warning", timeout=5)
            return
        saved = {x.id: x for x in self.project.model.segments}
        if saved.get(seg.id) != seg:
            self.notify(f"save first (ctrl+s): the build reads {seg.id} from {self.project.file.name}",
                        severity="warning", timeout=6)
            return
        if self.drives is None:
            self.notify("the drives are still being read: try again in a moment", timeout=4)
            return
        readable = [d for d in self.drives if d.info is not None]
        if not readable:
            self.notify("no readable drive: add one on the Drives tab (5); missing files are listed there",
                        severity="warning", timeout=6)
            return
        rows = {r.drive: r for r in self._coverage([seg])}
        default = best_drive_for(seg.id, list(rows.values()), [d.name for d in readable])
        choices = []
        for d in readable:
            r = rows.get(d.name)
            if r is None or r.frames == 0:
                text = f"{d.name}: no frames in {seg.id} ± margin (the build will fail)"
            else:
                text = f"{d.name}: {r.frames} frames in {seg.id} ± margin, {r.covered_share:.0%} of it covered"
            choices.append((d.name, text + ("   ← default" if d.name == default else "")))

        def chosen(name: str | None) -> None:
            if name:
                self._queue_build(seg.id, name)

        self.push_screen(BuildScreen(f"Build a visual map of {seg.id} ({seg.start_m:.0f}-{seg.end_m:.0f} m) from",
                                     choices, default), chosen)

    def _queue_build(self, segment_id: str, drive: str) -> None:
        self.report("info", f"queueing a map build of {segment_id} from drive {drive}")
        self._submit_worker(self.project.root, segment_id, drive)
        self.action_show_tab("jobs")

    @work(thread=True, group="jobs-submit")
    def _submit_worker(self, root: Path, segment_id: str, drive: str) -> None:
        from geoloc_studio.mapping.build import BuildConfig
        from geoloc_studio.mapping.jobs import JobQueue, MapJob

        try:
            with self._job_queue_lock:
                if self._job_queue is None:
                    self._job_queue = JobQueue(on_update=self._job_changed)
            job = MapJob(root, segment_id, drive, config=self.build_config or BuildConfig())
            self._job_queue.submit(job)
        except GeolocError as exc:
            self.call_from_thread(self.report, "error", f"map build of {segment_id}: {exc}")
            return
        except Exception as exc:  # noqa: BLE001 - shown in the log, never as a traceback on screen
            self.call_from_thread(self.report, "error", f"map build of {segment_id}: {exc}", detail=traceback.format_exc())
            return
        self._job_objects[job.id] = job
        self.post_message(JobUpdated(self._job_view(job, reload=True)))

    def _job_changed(self, job) -> None:
        """The queue's callback, in the job's thread: post a copy, at most every 0.25 s while running."""
        now = time.monotonic()
        last = self._job_posted.get(job.id)
        terminal = job.finished.is_set()
        if not terminal and last is not None and last[1] == job.status and now - last[0] < 0.25:
            return
        self._job_posted[job.id] = (now, job.status)
        self.post_message(JobUpdated(self._job_view(job, reload=terminal)))

    def _job_view(self, job, reload: bool) -> JobView:
        """A copy of ``job`` for the UI (in a worker thread: it reads the log and maybe project.toml)."""
        numbers = {}
        if job.status == "done" and job.result is not None:
            m = job.result.manifest
            numbers = {"points": m["counts"]["points"], "keyframes": m["counts"]["keyframes"],
                       "tiles": m["counts"]["tiles"], "bytes": m["bytes"]["total"],
                       "bytes_per_100m": m.get("bytes_per_100m"), "georef_rmse_m": m["georef"].get("rmse_m"),
                       "map_pack": self.project.relative(self.project.root / "maps" / job.segment_id)}
        builds = None
        if reload:
            with self._project_file_lock():
                builds = self._map_builds_on_disk()
        return JobView(job.id, job.segment_id, job.drive, job.status, float(job.fraction), job.message, job.error,
                       numbers, self.project.relative(job.log_path) if job.log_path else None,
                       _tail(job.log_path, LOG_TAIL_LINES),
                       tuple(builds) if builds is not None else None)

    def on_job_updated(self, message: JobUpdated) -> None:
        v = message.view
        prev = self.jobs.get(v.id)
        if prev is not None and _RANK[v.status] < _RANK[prev.status]:
            return  # the submitter's "queued" copy can arrive after the job's thread said "running"
        self.jobs[v.id] = v
        now = time.perf_counter()
        if v.status == "running":
            self._job_started.setdefault(v.id, now)
        if v.status in TERMINAL and v.id not in self._job_ended:
            self._job_ended[v.id] = now
            self._job_started.setdefault(v.id, now)
            self._report_job(v)
        if prev is None:
            self.job_selected = v.id  # a new job: show it
        if v.map_builds is not None and self.project is not None:
            self.project.model.map_builds = list(v.map_builds)
        if self._job_timer is None and self._active_jobs():
            self._job_timer = self.set_interval(1.0, self._tick_jobs)
        self._refresh_jobs()
        if prev is None or prev.status != v.status:
            self._refresh_drives()

    def _report_job(self, v: JobView) -> None:
        what = f"map build #{v.id} of {v.segment_id} from {v.drive}"
        if v.status == "done":
            n = v.numbers
            mb100 = f", {n['bytes_per_100m'] / 1e6:.2f} MB/100 m" if n.get("bytes_per_100m") else ""
            rmse = f", residual to GNSS {n['georef_rmse_m']:.3f} m" if isinstance(n.get("georef_rmse_m"), float) else ""
            self.report("done", f"{what} done: {n.get('points', 0):,} points, {n.get('bytes', 0) / 1e6:.2f} MB{mb100}{rmse}")
        elif v.status == "cancelled":
            self.report("warning", f"{what} cancelled")
        else:
            self.report("error", f"{what} failed: {v.error}")

    def _tick_jobs(self) -> None:
        # A job cancelled while queued finishes without a callback: notice it here.
        for job_id, job in self._job_objects.items():
            view = self.jobs.get(job_id)
            if job.finished.is_set() and view is not None and view.status not in TERMINAL:
                self._job_posted[job_id] = (time.monotonic(), job.status)
                self._final_view_worker(job)
        if not self._active_jobs() and self._job_timer is not None:
            self._job_timer.stop()
            self._job_timer = None
        self._refresh_jobs()

    @work(thread=True, group="jobs-view")
    def _final_view_worker(self, job) -> None:
        self.post_message(JobUpdated(self._job_view(job, reload=True)))

    def _elapsed(self) -> dict[int, float | None]:
        now = time.perf_counter()
        return {i: (self._job_ended.get(i, now) - t0) for i, t0 in self._job_started.items()}

    def _refresh_jobs(self) -> None:
        jobs = sorted(self.jobs.values(), key=lambda j: j.id)
        self.main.query_one("#jobs-panel").show(jobs, self._elapsed(), self.job_selected)

    def on_job_chosen(self, message: JobChosen) -> None:
        if message.job_id != self.job_selected:
            self.job_selected = message.job_id
            self._refresh_jobs()

    def action_cancel_job(self) -> None:
        job = self._job_objects.get(self.job_selected) if self.job_selected is not None else None
        if job is None or job.finished.is_set():
            self.notify("no queued or running map build selected (Jobs tab, 6)", timeout=3)
            return
        job.cancel()
        self.report("info", f"cancelling map build #{job.id} of {job.segment_id} ...")

    def on_unmount(self) -> None:
        # Builds stop at their next cancel check instead of running on behind a closed app.
        for job in self._active_jobs():
            job.cancel()

    # ------------------------------------------------------------------ command palette
    def get_system_commands(self, screen: Screen):
        yield from super().get_system_commands(screen)
        for a in ACTIONS:
            if a.action == "quit":
                continue  # the default palette already offers Quit
            yield SystemCommand(f"{a.title}", f"keys: {a.shown_keys}", functools.partial(self.run_action, a.action))


def _edits():
    """The edit commands, imported on first use (they pull in the forecast package)."""
    from geoloc_studio.app import edits

    return edits


def _sample_modes(chainage_m: np.ndarray, segments, forecast) -> np.ndarray:
    """The map's mode per route sample (the forecast's ``unknown`` only when it has these samples)."""
    from geoloc_studio.forecast.segments import mode_per_sample

    unknown = forecast.unknown if forecast is not None and forecast.n_samples == chainage_m.size else None
    return mode_per_sample(chainage_m, segments, unknown)


def _tail(path, n: int) -> tuple[str, ...]:
    """The last ``n`` lines of a text file (its last 8 kB at most); () if it cannot be read."""
    if path is None:
        return ()
    try:
        with open(path, "rb") as fh:
            fh.seek(0, 2)
            size = fh.tell()
            fh.seek(max(size - 8192, 0))
            lines = fh.read().decode("utf-8", "replace").splitlines()
    except OSError:
        return ()
    return tuple(lines[-n:])


def _dop(value: float) -> str:
    return "-" if not np.isfinite(value) else f"{value:.1f}"
