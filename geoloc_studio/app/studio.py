"""The Textual app: a thin shell over the project model, the forecast and the segment _edits()."""

from __future__ import annotations

import dataclasses
import functools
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
from geoloc_studio.app.drawing import MODE_GNSS, MODE_VISUAL, DonutData, RouteLayer, StripData
from geoloc_studio.app.history import History, Snapshot
from geoloc_studio.app.loader import Samples, StudioData, sample_modes
from geoloc_studio.app.messages import (
    ChecksDone,
    CursorMoved,
    EpochChosen,
    ForecastFailed,
    ForecastFinished,
    ForecastProgress,
    ProjectLoaded,
    SegmentChosen,
    SettingsEdited,
)
from geoloc_studio.errors import CancelledError, GeolocError

# Tracks drawn this long either side of the time marker (a whole day of tracks hides the mask).
TRACK_HALF_SPAN_S = 3600.0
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

    def __init__(self, project_path: str | Path | None = None, *, run_forecast: bool = False, watch_css: bool = False):
        """``run_forecast``: start the forecast right after opening when none is cached (the demo)."""
        super().__init__(watch_css=watch_css)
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
            modes = sample_modes(s.chainage_m, segs, forecast)
            labels = [
                ((x.start_m + x.end_m) / 2, x.id, MODE_VISUAL if x.mode == "visual" else MODE_GNSS) for x in segs
            ]
            m.set_layers(self.data.raster, RouteLayer(s.x_m, s.y_m, s.chainage_m, modes, self.cursor, labels))
        else:
            m.set_layers(self.data.raster, None)
        strip = self._strip_data()
        for sid in ("#strip", "#segments-strip"):
            self.main.query_one(sid).set_data(strip)
        self._refresh_table()
        self._refresh_sky()
        self._refresh_summary()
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
        if f is None:
            return None
        inside = (f.chainage_m >= seg.start_m) & (f.chainage_m <= seg.end_m)
        return float(np.min(f.availability[inside])) if inside.any() else None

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
            "del delete  t toggle mode  e note  ctrl+z/ctrl+y undo/redo  enter go to[/]"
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
        f = self.data.forecast
        pdop = np.nan_to_num(np.asarray(f.pdop[i], dtype=np.float64), nan=np.inf)
        return (np.asarray(f.usable[i]) >= self.settings.min_satellites) & (pdop <= self.settings.max_pdop)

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
            ("predicted map-pack storage", _edits().storage_text(denied)),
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
        if f is None or self.settings is None:
            return False
        now = self.settings.model_dump(mode="json")
        return any(f.settings.get(k) != v for k, v in now.items())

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
    TAB_FOCUS = {"route": "#map", "sky": "#donut", "segments": "#table", "log": "#log-panel"}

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
        model = self.project.model
        previous = (model.segments, model.forecast)
        try:
            model.segments = list(self.segments)
            model.forecast = self.settings
            self.project.save()
        except Exception:
            model.segments, model.forecast = previous
            raise
        self.history.mark_saved()
        self.report("done", f"saved {self.project.file}")
        self._refresh_status()
        return True

    async def action_quit(self) -> None:
        from geoloc_studio.app.screens.confirm import QuitScreen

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


def _dop(value: float) -> str:
    return "-" if not np.isfinite(value) else f"{value:.1f}"
