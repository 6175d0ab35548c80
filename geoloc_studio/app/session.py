"""What the studio works on, without any Textual: the project, its edit history, the forecast, the
route cursor, the drives, the map build jobs, and saving.

The panes read from one :class:`Session` and change it through its methods; each method returns
the :class:`Change` flags of what it changed, which the app hands to every pane to redraw.
"""

from __future__ import annotations

import contextlib
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from geoloc_studio.app.changes import Change
from geoloc_studio.app.history import History, Snapshot
from geoloc_studio.app.loader import Samples, StudioData, glance_for
from geoloc_studio.errors import GeolocError

if TYPE_CHECKING:
    import numpy as np

    from geoloc_studio.forecast.start_screen import SlotSummary

# Tracks drawn this long either side of the time marker (a whole day of tracks hides the mask).
TRACK_HALF_SPAN_S = 3600.0
CONSTELLATION_KEYS = {"gps": "G", "galileo": "E", "glonass": "R", "beidou": "C", "qzss": "J"}
LOG_TAIL_LINES = 14
_RANK = {"queued": 0, "running": 1, "done": 2, "failed": 2, "cancelled": 2}


@dataclass(frozen=True)
class JobView:
    """What the app shows of a map build job, copied in the job's thread (the job keeps changing)."""

    id: int
    segment_id: str
    drive: str
    status: str
    fraction: float
    message: str
    error: str | None
    numbers: dict = field(default_factory=dict)  # the pack's numbers when done
    log_path: str | None = None
    log_tail: tuple[str, ...] = ()
    map_builds: tuple | None = None  # project.toml's map_builds as the job left them (terminal states)
    title: str | None = None  # what the job is, when it is not one segment's build from one drive


@dataclass
class JobTimes:
    """When the UI first saw each job running and finished (for the elapsed column)."""

    started: dict[int, float] = field(default_factory=dict)
    ended: dict[int, float] = field(default_factory=dict)

    def elapsed(self) -> dict[int, float]:
        now = time.perf_counter()
        return {i: self.ended.get(i, now) - t0 for i, t0 in self.started.items()}


class Session:
    """The open project and everything the surveyor does with it (one per app)."""

    def __init__(self, build_config=None):
        self.build_config = build_config
        self.project = None
        self.history: History | None = None
        self.data = StudioData(None, None, None, [])
        self.findings: list | None = None
        self.checks_error: str | None = None
        self.cursor = 0
        self.epoch = 0
        self.shown = set(CONSTELLATION_KEYS)
        self.whole_window = False
        self.last_search = ""  # the last note search (``/`` offers it again)
        self.selected_id: str | None = None
        self._sky_cache: tuple[int, tuple] | None = None
        self._time_of_day: tuple[tuple, object] | None = None  # (forecast id, fix rule) -> forecast.timeofday.TimeOfDay
        self._segment_series: tuple[tuple, object] | None = None
        self._glonass: tuple[int, object] | None = None  # (forecast id, satellites.glonass.GlonassSlots)
        self.drives: list | None = None  # ProjectDrive per project drive, once read
        self.drive_selected: str | None = None
        self.show_track = True
        self.jobs: dict[int, JobView] = {}
        self.job_selected: int | None = None
        self.job_objects: dict[int, object] = {}  # id -> MapJob (owned by the queue's thread)
        self.job_times = JobTimes()
        # The thread keeping the start screen after the last save or forecast (tests join it).
        self.keeping = None

    # ------------------------------------------------------------------ opening
    def open(self, project, data: StudioData) -> list[str]:
        """Take a freshly loaded project; returns what to tell the user about it."""
        self.project = project
        self.data = data
        self.findings = None
        self.checks_error = None
        self.history = History(Snapshot(tuple(project.model.segments), project.model.forecast, "opened"))
        self.cursor = 0
        self.epoch = 0
        self._sky_cache = None
        self._glonass = None
        notes = []
        from geoloc_studio.forecast.start_screen import opening_segments

        # (the glance's proposals are the forecast's; the same rule as the kept start screen's)
        proposed, taken = opening_segments(project.model.segments, data.forecast or data.glance)
        if taken:
            self.history.push(Snapshot(tuple(proposed), self.settings, "segments proposed by the cached forecast"))
            notes.append(f"{len(proposed)} segment(s) proposed by the cached forecast (not saved yet: ctrl+s)")
        segs = self.segments
        self.selected_id = segs[0].id if segs else None
        self.drives = None
        self.drive_selected = None
        return notes

    def take_arrays(self, data: StudioData) -> Change:
        """The forecast's arrays, the route samples and the DSM overview, read after the first full
        screen showed the forecast's glance alone. Were the inputs changed meanwhile, the cache no
        longer fits: the forecast is then dropped (as at any open), not shown from the glance."""
        shown = self.data.glance
        self.data = data
        if data.glance is None or data.glance.inputs_hash != shown.inputs_hash:
            self.data.errors.append("the cached forecast no longer fits the project (its inputs changed as it "
                                    "opened): press f to run it")
            return Change.PROJECT | Change.FORECAST
        return Change.FORECAST

    # ------------------------------------------------------------------ state
    @property
    def segments(self) -> list:
        return list(self.history.current.segments) if self.history else []

    @property
    def ordered_segments(self) -> list:
        return sorted(self.segments, key=lambda x: x.start_m)

    @property
    def settings(self):
        return self.history.current.settings if self.history else None

    @property
    def dirty(self) -> bool:
        return self.history is not None and self.history.dirty

    @property
    def samples(self) -> Samples | None:
        return self.data.samples

    @property
    def forecast(self):
        return self.data.forecast

    @property
    def n_samples(self) -> int:
        s = self.samples
        return 0 if s is None else len(s.chainage_m)

    @property
    def cursor_m(self) -> float:
        s = self.samples
        return float(s.chainage_m[self.cursor]) if s is not None and len(s.chainage_m) else 0.0

    def selected_segment(self):
        return next((s for s in self.segments if s.id == self.selected_id), None)

    def segment_at_cursor(self):
        c = self.cursor_m
        return next((s for s in self.segments if s.start_m <= c <= s.end_m), None)

    @property
    def glance(self):
        """What the Overview shows of the forecast (``forecast.glance.ForecastGlance``): there at
        start before the forecast's arrays (``forecast``) load, and with them after."""
        return self.data.glance

    # ------------------------------------------------------------------ cursor, selection, time
    def move_cursor(self, index: int) -> Change:
        """Put the cursor on sample ``index`` (clamped); the segment under it becomes the selected one."""
        import numpy as np
        if not self.n_samples:
            return Change.NONE
        self.cursor = int(np.clip(index, 0, self.n_samples - 1))
        changed = Change.CURSOR
        seg = self.segment_at_cursor()
        if seg is not None and seg.id != self.selected_id:
            self.selected_id = seg.id
            changed |= Change.SELECTION
        return changed

    def select(self, segment_id: str | None) -> Change:
        if segment_id == self.selected_id:
            return Change.NONE
        self.selected_id = segment_id
        return Change.SELECTION

    def first_sample_in(self, seg) -> int:
        """The first sample inside ``seg`` (so that split and the info panel see it)."""
        import numpy as np
        ch = self.samples.chainage_m
        i = int(np.searchsorted(ch, seg.start_m - 1e-9))
        if i >= len(ch) or ch[i] > seg.end_m:
            i = int(np.argmin(np.abs(ch - seg.start_m)))
        return min(i, len(ch) - 1)

    def goto_segment(self, seg) -> Change:
        changed = self.select(seg.id)
        return changed | self.move_cursor(self.first_sample_in(seg))

    def go_to(self, text: str) -> tuple[Change, str]:
        """Move the cursor to what ``text`` names: a segment id (its start) or a chainage
        (``1250``, ``1.25km``). Returns the changes and where it went; raises GeolocError saying
        why ``text`` names nowhere."""
        import numpy as np

        from geoloc_studio.forecast.segments import find_segment
        from geoloc_studio.route.chainage import parse_chainage_m

        if self.samples is None or not self.n_samples:
            raise GeolocError("no route loaded yet")
        seg = find_segment(self.segments, text)
        if seg is not None:
            return self.goto_segment(seg), f"{seg.id} ({seg.start_m:.0f}-{seg.end_m:.0f} m, {seg.mode})"
        if text.strip().lower().startswith("seg"):
            ids = ", ".join(x.id for x in self.ordered_segments) or "none yet"
            raise GeolocError(f"no segment {text.strip()!r}: the segments are {ids}")
        ch = self.samples.chainage_m
        target_m = parse_chainage_m(text, float(ch[-1]))
        i = int(np.argmin(np.abs(ch - target_m)))
        return self.move_cursor(i), f"{target_m:,.0f} m (the sample at {ch[i]:,.1f} m)"

    def search_notes(self, query: str) -> tuple[Change, str]:
        """Go to the next segment after the cursor whose note (or id) contains ``query`` (round
        to the first one after the last). Returns the changes and what was found; raises GeolocError
        when nothing matches."""
        from geoloc_studio.forecast.segments import search_notes

        self.last_search = query
        hits = search_notes(self.segments, query)
        if not hits:
            raise GeolocError(f"no segment note (or id) contains {query.strip()!r}")
        c = self.cursor_m
        ahead = [h for h in hits if h.start_m > c + 1e-6]
        target = ahead[0] if ahead else hits[0]
        where = f"{target.id} ({target.start_m:.0f}-{target.end_m:.0f} m): match {hits.index(target) + 1} of {len(hits)}"
        if not ahead and len(hits) > 1:
            where += " (none further on: back to the first)"
        return self.goto_segment(target), f"{where}, note: {target.note or '(none)'}"

    def neighbour_segment(self, direction: int) -> tuple[object | None, bool]:
        """The next (``direction`` > 0) or previous segment from the cursor, and whether that
        wrapped round the route's end (there was none further that way)."""
        segs = self.ordered_segments
        if not segs:
            return None, False
        c = self.cursor_m
        if direction > 0:
            ahead = [x for x in segs if x.start_m > c + 1e-6]
            return (ahead[0], False) if ahead else (segs[0], True)
        cur = self.segment_at_cursor()
        behind = [x for x in segs if x.start_m < (cur.start_m if cur else c) - 1e-6]
        return (behind[-1], False) if behind else (segs[-1], True)

    def set_epoch(self, index: int) -> Change:
        import numpy as np
        f = self.forecast
        if f is None:
            return Change.NONE
        self.epoch = int(np.clip(index, 0, f.n_epochs - 1))
        return Change.SKY

    def toggle_constellation(self, name: str) -> Change:
        self.shown ^= {name}
        return Change.SKY

    def toggle_window(self) -> Change:
        self.whole_window = not self.whole_window
        return Change.SKY

    # ------------------------------------------------------------------ what the views show
    def sky_tracks(self):
        """(az, el, usable) per satellite and epoch at the cursor sample (cached per sample)."""
        f = self.forecast
        if f is None:
            return None
        if self._sky_cache is None or self._sky_cache[0] != self.cursor:
            self._sky_cache = (self.cursor, f.sky_tracks(self.cursor))
        return self._sky_cache[1]

    def track_span(self) -> tuple[int, int] | None:
        """Epochs of the tracks drawn around the marker (None: the whole window)."""
        if self.whole_window:
            return None
        step_s = max(float(self.settings.step_s), 1.0)
        half = max(int(round(TRACK_HALF_SPAN_S / step_s)), 1)
        return (self.epoch - half, self.epoch + half + 1)

    def route_layer(self):
        """The route map's route: samples coloured by mode, the cursor, the segment labels."""
        from geoloc_studio.app.drawing import MODE_GNSS, MODE_VISUAL, RouteLayer

        s = self.samples
        if s is None:
            return None
        labels = [((x.start_m + x.end_m) / 2, x.id, MODE_VISUAL if x.mode == "visual" else MODE_GNSS)
                  for x in self.segments]
        return RouteLayer(s.x_m, s.y_m, s.chainage_m, self.sample_modes(), self.cursor, labels)

    def track_layer(self):
        """The selected drive's GNSS track for the map (None: hidden, or no readable drive)."""
        from geoloc_studio.app.drawing import TrackLayer

        d = self.drive(self.drive_selected)
        if not self.show_track or d is None or d.fix_x_m is None:
            return None
        return TrackLayer(d.fix_x_m, d.fix_y_m, d.fix_status)

    def strip_data(self):
        """The chainage strip: usable satellites along the route, the segments, the cursor."""
        import numpy as np

        from geoloc_studio.app.drawing import StripData

        f = self.forecast
        if f is None or self.settings is None:
            return None
        ordered = self.ordered_segments
        ids = [x.id for x in ordered]
        return StripData(
            f.chainage_m, np.asarray(f.min_usable), np.asarray(f.mean_usable),
            int(self.settings.min_satellites), [(x.start_m, x.end_m, x.mode) for x in ordered], self.cursor_m,
            ids.index(self.selected_id) if self.selected_id in ids else None,
        )

    def glonass_slots(self):
        """The GLONASS slots (``satellites.glonass.GlonassSlots``) of the forecast's satellites, from
        their stored positions: once per forecast (None before one)."""
        from geoloc_studio.satellites.glonass import slots_from_positions

        f = self.forecast
        if f is None:
            return None
        if self._glonass is None or self._glonass[0] != id(f):
            self._glonass = (id(f), slots_from_positions(f.sat_ecef_m, f.times_utc, f.sat_name, f.sat_constellation))
        return self._glonass[1]

    def satellite_labels(self) -> list[str]:
        """The label of each forecast satellite as a receiver shows it (``G13``, ``E11``, ``R07``)."""
        from geoloc_studio.app.drawing import short_label

        f, slots = self.forecast, self.glonass_slots()
        if f is None:
            return []
        return [short_label(str(n), str(c), int(slots.slot[k])) for k, (n, c) in enumerate(zip(f.sat_name, f.sat_constellation))]

    def glonass_summary(self) -> SlotSummary | None:
        """The Overview's GLONASS row, from the forecast's glance (``forecast.start_screen.glonass_summary``)."""
        from geoloc_studio.forecast.start_screen import glonass_summary

        return glonass_summary(self.glance)

    def donut_data(self, labels: bool = True):
        """The sky donut at the cursor sample and epoch (None before a forecast)."""
        import numpy as np

        from geoloc_studio.app.drawing import DonutData

        f = self.forecast
        tracks = self.sky_tracks()
        if f is None or tracks is None:
            return None
        az, el, usable = tracks
        self.epoch = int(np.clip(self.epoch, 0, f.n_epochs - 1))
        return DonutData(
            f.azimuths_deg, f.horizon_deg[self.cursor], az, el, usable,
            [str(n) for n in f.sat_name], [str(c) for c in f.sat_constellation],
            self.epoch, frozenset(self.shown), float(self.settings.elevation_cutoff_deg), self.track_span(),
            labels=labels, slots=tuple(int(x) for x in self.glonass_slots().slot),
        )

    def fix(self, i: int) -> np.ndarray:
        """Epochs with a fix at sample ``i``, by the rule behind the forecast's availability."""
        from geoloc_studio.forecast.visibility import fix_mask

        f = self.forecast
        return fix_mask(f.usable[i], f.pdop[i], self.settings.min_satellites, self.settings.max_pdop)

    def segment_availability(self, seg) -> float | None:
        f = self.forecast
        return None if f is None else f.worst_availability(seg.start_m, seg.end_m)

    def sample_modes(self) -> np.ndarray:
        """The map's mode per route sample (the forecast's ``unknown`` only when it has these samples)."""
        from geoloc_studio.forecast.segments import mode_per_sample

        s, f = self.samples, self.forecast
        unknown = f.unknown if f is not None and f.n_samples == s.chainage_m.size else None
        return mode_per_sample(s.chainage_m, self.segments, unknown)

    def summary_rows(self) -> list[tuple[str, str | SlotSummary]] | None:
        """The Overview's summary (``forecast.start_screen.summary_rows``); the forecast's part from
        its glance (at start the route samples and the forecast's arrays are not loaded yet: the
        glance has their numbers)."""
        from geoloc_studio.forecast.start_screen import summary_rows

        length = self.route_length_m()
        if length is None:
            return None
        return summary_rows(length, self.segments, self.settings,
                            self.project.model.map_builds if self.project else (), self.glance)

    def route_length_m(self) -> float | None:
        """The route's length from its samples, else from the forecast's glance (None: neither loaded)."""
        s, f = self.samples, self.glance
        if s is not None:
            return float(s.chainage_m[-1]) if len(s.chainage_m) else 0.0
        return None if f is None else f.last_chainage_m

    # ------------------------------------------------------------------ time of day
    def time_of_day(self):
        """The forecast's per-epoch series under the current fix rule (computed once per forecast
        and rule, so that a cursor move only indexes into it); None before a forecast."""
        from geoloc_studio.forecast.timeofday import time_of_day

        f = self.forecast
        if f is None or self.settings is None:
            return None
        key = (id(f), int(self.settings.min_satellites), float(self.settings.max_pdop))
        if self._time_of_day is None or self._time_of_day[0] != key:
            self._time_of_day = (key, time_of_day(f, key[1], key[2]))
        return self._time_of_day[1]

    def sample_series(self):
        """The cursor sample over the forecast window (``forecast.timeofday.SampleSeries``)."""
        tod = self.time_of_day()
        return None if tod is None else tod.at_sample(self.cursor)

    def segment_series(self, seg):
        """``seg`` over the forecast window (``forecast.timeofday.SegmentSeries``), kept until it or the forecast changes."""
        tod = self.time_of_day()
        if tod is None or seg is None:
            return None
        key = (id(tod), seg.start_m, seg.end_m)
        if self._segment_series is None or self._segment_series[0] != key:
            self._segment_series = (key, tod.over_segment(seg.start_m, seg.end_m))
        return self._segment_series[1]

    # ------------------------------------------------------------------ edits
    def edit(self, label: str, new_segments: list, select: str | None = None) -> Change:
        """Record a segment edit (undoable); ``select`` becomes the selected segment."""
        if self.history is None:
            return Change.NONE
        self.history.push(Snapshot(tuple(new_segments), self.settings, label))
        if select is not None:
            self.selected_id = select
        elif self.selected_segment() is None:
            self.selected_id = None
        return Change.SEGMENTS | Change.SELECTION

    def set_settings(self, settings, field_name: str) -> Change:
        if self.history is None or settings == self.settings:
            return Change.NONE
        self.history.push(Snapshot(self.history.current.segments, settings, f"set {field_name}"))
        return Change.SEGMENTS

    def step_history(self, forward: bool) -> Snapshot | None:
        """Undo (or redo) one edit; returns the edit's snapshot, None when there is nothing to step."""
        if self.history is None:
            return None
        done = self.history.redo() if forward else self.history.undo()
        if done is not None and self.selected_segment() is None:
            seg = self.segment_at_cursor()
            self.selected_id = seg.id if seg else None
        return done

    def take_forecast(self, result) -> list:
        """A new forecast result: its samples, its proposals merged into the segments (undoable).

        Returns the disagreements between the proposals and manual segments.
        """
        import numpy as np
        self.data.forecast = result
        self.data.glance = glance_for(self.project, result)
        self.data.samples = Samples(result.chainage_m, result.x_m, result.y_m)
        self._sky_cache = None
        self._glonass = None
        self.cursor = int(np.clip(self.cursor, 0, result.n_samples - 1))
        new_segments, disagreements = _edits().segments_from_result(result, self.segments)
        if self.history is not None and tuple(new_segments) != self.history.current.segments:
            self.history.push(Snapshot(tuple(new_segments), self.settings, "forecast"))
        # The cache and its glance are new, so the kept start screen no longer fits them: keep the
        # one a fresh start of the project as saved draws now (with this forecast if it was run with
        # the saved settings, else with none, as that start would find it).
        self._keep_start_screen()
        return disagreements

    def _keep_start_screen(self) -> None:
        from geoloc_studio.forecast.start_screen import keep_start_screen_later

        self.keeping = keep_start_screen_later(self.project, self.route_length_m())

    def project_for_forecast(self):
        """The project as edited (unsaved settings and segments included), without saving it."""
        from geoloc_studio.project import Project

        model = self.project.model.model_copy(update={"forecast": self.settings, "segments": self.segments})
        return Project(self.project.root, model, self.project._document)

    # ------------------------------------------------------------------ the project file
    def disk_changes(self) -> list[str]:
        """Keys another program (the CLI, an editor, a map build) saved since the project was read."""
        return self.project.disk_changes() if self.project is not None else []

    def take_disk_changes(self) -> Change:
        """Take in what was saved on disk meanwhile. Without unsaved edits the segments and settings
        follow the file; with them, only the model underneath does (a save then merges the edits into
        the file, or refuses when both sides changed the same value)."""
        self.project.merge_from_disk()
        if self.dirty or self.history is None:
            return Change.NONE
        model = self.project.model
        if (tuple(model.segments), model.forecast) != (self.history.current.segments, self.history.current.settings):
            self.history = History(Snapshot(tuple(model.segments), model.forecast, "reloaded from disk"))
            if self.selected_id not in {s.id for s in model.segments}:
                self.selected_id = model.segments[0].id if model.segments else None
        self.drives = None
        return Change.SEGMENTS | Change.DRIVES | Change.JOBS | Change.SAVED

    def reload_from_disk(self) -> Change:
        """Read the project file again, dropping unsaved edits."""
        self.project.reload()
        model = self.project.model
        self.history = History(Snapshot(tuple(model.segments), model.forecast, "reloaded from disk"))
        if self.selected_id not in {s.id for s in model.segments}:
            self.selected_id = model.segments[0].id if model.segments else None
        self.drives = None
        return Change.SEGMENTS | Change.SELECTION | Change.DRIVES | Change.JOBS | Change.SAVED

    def save(self) -> None:
        """Write the edited segments and settings to project.toml (atomically, keeping comments)."""
        segments, settings = list(self.segments), self.settings

        def edits(model) -> None:
            model.segments = segments
            model.forecast = settings

        self.write_project(edits)
        self.history.mark_saved()

    def write_project(self, change) -> None:
        """Apply ``change(model)`` to the project model and save it, as one step.

        Map build jobs write ``map_builds`` into project.toml themselves (from their thread). So
        the save holds the jobs' file lock and takes ``map_builds`` from the file first: a save
        never writes stale build rows, and a job never interleaves with it.
        """
        model = self.project.model
        previous = (model.segments, model.forecast, model.inputs.drives, model.map_builds)
        with self.project_file_lock():
            try:
                builds = self.map_builds_on_disk()
                if builds is not None:
                    model.map_builds = builds
                change(model)
                self.project.save()
            except Exception:
                model.segments, model.forecast, model.inputs.drives, model.map_builds = previous
                raise
            # The next start draws what a fresh start of the saved project shows (not this session's
            # cursor or selection), kept now: otherwise every start after a save was a cold one.
            self._keep_start_screen()

    @staticmethod
    def project_file_lock():
        # No job has run in this process unless the jobs module is loaded: nothing to wait for then.
        jobs = sys.modules.get("geoloc_studio.mapping.jobs")
        return jobs.project_file_lock() if jobs is not None else contextlib.nullcontext()

    def map_builds_on_disk(self) -> list | None:
        """``map_builds`` as project.toml holds them now (None if the file cannot be read)."""
        from geoloc_studio.project import Project

        try:
            return list(Project.load(self.project.root).model.map_builds)
        except GeolocError:
            return None

    def register_drive(self, entry) -> None:
        """Record a drive entry in project.toml (only the drive: unsaved edits stay unsaved)."""

        def register(model) -> None:
            model.inputs.drives = [d for d in model.inputs.drives if d.name != entry.name] + [entry]

        self.write_project(register)

    # ------------------------------------------------------------------ drives
    def drive(self, name: str | None):
        return next((d for d in self.drives or [] if d.name == name), None)

    def readable_drives(self) -> list:
        return [d for d in self.drives or [] if d.info is not None]

    def take_drives(self, drives: list, select: str | None = None) -> Change:
        self.drives = drives
        readable = [d.name for d in self.readable_drives()]
        if select in readable:
            self.drive_selected = select
        elif self.drive_selected not in readable:
            self.drive_selected = readable[0] if readable else None
        return Change.DRIVES

    def coverage(self, segments) -> list:
        from geoloc_studio.drives.project_drives import segment_coverage

        return segment_coverage(self.drives or [], segments, float(self.settings.margin_m))

    # ------------------------------------------------------------------ map build jobs
    def active_jobs(self) -> list:
        return [j for j in self.job_objects.values() if not j.finished.is_set()]

    def take_job_view(self, view) -> tuple[Change, bool, bool]:
        """Record a job's new state; returns (changes, is it new, did it just end)."""
        from geoloc_studio.project.model import TERMINAL_STATUSES
        prev = self.jobs.get(view.id)
        if prev is not None and (prev.status in TERMINAL_STATUSES or _RANK[view.status] < _RANK[prev.status]):
            # The submitter's "queued" copy can arrive after "running"; and a job that has ended does
            # not change: a later copy (the submitter's, of a job that failed at once) only re-read it.
            return Change.NONE, False, False
        self.jobs[view.id] = view
        now = time.perf_counter()
        times = self.job_times
        if view.status == "running":
            times.started.setdefault(view.id, now)
        ended = view.status in TERMINAL_STATUSES and view.id not in times.ended
        if ended:
            times.ended[view.id] = now
            times.started.setdefault(view.id, now)
        if prev is None:
            self.job_selected = view.id  # a new job: show it
        if view.map_builds is not None and self.project is not None:
            self.project.model.map_builds = list(view.map_builds)
        changed = Change.JOBS
        if prev is None or prev.status != view.status:
            changed |= Change.DRIVES  # the coverage table's build column
        return changed, prev is None, ended

    def job_view(self, job, reload: bool) -> JobView:
        """A copy of ``job`` for the UI (in a worker thread: it reads the log and maybe project.toml)."""
        numbers = {}
        if job.status == "done" and job.result is not None:
            m = job.result.manifest
            numbers = {"points": m["counts"]["points"], "keyframes": m["counts"]["keyframes"],
                       "tiles": m["counts"]["tiles"], "bytes": m["bytes"]["total"],
                       "bytes_per_100m": m.get("bytes_per_100m"),
                       "bytes_per_100m_segment": m.get("bytes_per_100m_segment"),
                       "georef_rmse_m": m["georef"].get("rmse_m"),
                       "map_pack": self.project.relative(self.project.root / "maps" / job.segment_id)}
        builds = None
        if reload:
            with self.project_file_lock():
                builds = self.map_builds_on_disk()
        return JobView(job.id, job.segment_id, job.drive, job.status, float(job.fraction), job.message, job.error,
                       numbers, self.project.relative(job.log_path) if job.log_path else None,
                       _tail(job.log_path, LOG_TAIL_LINES),
                       tuple(builds) if builds is not None else None, getattr(job, "title", None))

    def active_job_for(self, segment_id: str):
        from geoloc_studio.project.model import TERMINAL_STATUSES
        active = [j for j in self.jobs.values() if j.segment_id == segment_id and j.status not in TERMINAL_STATUSES]
        return active[-1] if active else None

    def last_build_of(self, segment_id: str):
        rows = [b for b in self.project.model.map_builds if b.segment_id == segment_id]
        return rows[-1] if rows else None

    def build_blocker(self, seg) -> str | None:
        """Why ``seg`` cannot be built now (None: it can)."""
        if seg.mode != "visual":
            return f"{seg.id} is a GNSS segment: only visual segments get a map (t toggles the mode)"
        saved = {x.id: x for x in self.project.model.segments}
        if saved.get(seg.id) != seg:
            return f"save first (ctrl+s): the build reads {seg.id} from {self.project.file.name}"
        if self.drives is None:
            return "the drives are still being read: try again in a moment"
        if not self.readable_drives():
            return "no readable drive: add one on the Drives tab (5); missing files are listed there"
        return None

    # ------------------------------------------------------------------ exports
    def export_sky(self) -> Path:
        """Write the sky plot as the Sky tab shows it (same tracks, span, marker epoch and
        constellations) as SVG and PNG under PROJECT/exports; returns the SVG path."""
        import numpy as np

        from geoloc_studio.forecast.skyplot import SkyTrack, skyplot_png, skyplot_svg
        from geoloc_studio.fsutil import atomic_write_bytes, atomic_write_text

        f = self.forecast
        az, el, usable = self.sky_tracks()
        el = np.array(el, dtype=np.float64)
        span = self.track_span()
        first, last = (0, f.n_epochs) if span is None else (max(span[0], 0), min(span[1], f.n_epochs))
        el[:, :first] = np.nan
        el[:, last:] = np.nan
        names = [str(n) for n in f.sat_name]
        consts = [str(c) for c in f.sat_constellation]
        labels = self.satellite_labels()
        sky = [
            SkyTrack(labels[k], consts[k], az[k], el[k], usable[k], detail=f"{labels[k]} = {names[k]}")
            for k in range(az.shape[0]) if consts[k] in self.shown
        ]
        t0, t1, te = (_minute(f.times_utc[i]) for i in (first, last - 1, self.epoch))
        title = f"{self.project.model.name}: {self.cursor_m:.0f} m, {te} UTC (epoch {self.epoch + 1} of {f.n_epochs})"
        subtitle = f"tracks {t0} to {t1} UTC; markers at {te} UTC"
        horizon = f.horizon_deg[self.cursor]
        cutoff = float(self.settings.elevation_cutoff_deg)
        stem = self.project.root / "exports" / f"sky_{self.cursor_m:06.0f}m_epoch{self.epoch + 1:03d}"
        atomic_write_text(stem.with_suffix(".svg"), skyplot_svg(
            f.azimuths_deg, horizon, sky, marker_index=self.epoch, cutoff_deg=cutoff, title=title, subtitle=subtitle))
        atomic_write_bytes(stem.with_suffix(".png"), skyplot_png(
            f.azimuths_deg, horizon, sky, marker_index=self.epoch, cutoff_deg=cutoff, title=title, subtitle=subtitle))
        return stem.with_suffix(".svg")

    def export_time_of_day(self) -> Path:
        """Write the Time tab's charts (the cursor sample, the selected segment, the time marker)
        as SVG and PNG under PROJECT/exports; returns the SVG path."""
        from geoloc_studio.forecast.timeplot import timeplot_png, timeplot_svg
        from geoloc_studio.fsutil import atomic_write_bytes, atomic_write_text

        sample = self.sample_series()
        seg = self.selected_segment()
        segment = self.segment_series(seg)
        label = f"{seg.id} ({seg.start_m:.0f}-{seg.end_m:.0f} m, {seg.mode})" if seg is not None else ""
        where = f"{self.cursor_m:.0f} m" + (f", segment {seg.id}" if seg is not None else "")
        kwargs = {"title": f"{self.project.model.name}: time of day at {where}", "segment_label": label,
                  "marker_index": self.epoch}
        stem = self.project.root / "exports" / (f"time_{self.cursor_m:06.0f}m" + (f"_{seg.id}" if seg is not None else ""))
        atomic_write_text(stem.with_suffix(".svg"), timeplot_svg(sample, segment, **kwargs))
        atomic_write_bytes(stem.with_suffix(".png"), timeplot_png(sample, segment, **kwargs))
        return stem.with_suffix(".svg")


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


def _minute(t: np.datetime64) -> str:
    return str(t.astype("datetime64[m]")).replace("T", " ")


def _edits():
    """The edit commands, imported on first use (they pull in the forecast package)."""
    from geoloc_studio.app import edits

    return edits
