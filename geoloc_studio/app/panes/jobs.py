"""The Jobs tab: map builds queued from the Segments tab, run one after another in the background."""

from __future__ import annotations

import threading
import time

from textual import on, work
from textual.app import ComposeResult
from textual.widget import Widget

from geoloc_studio.app.actions import Action
from geoloc_studio.app.messages import JobChosen, JobUpdated
from geoloc_studio.app.panes.base import Pane
from geoloc_studio.app.panes.viewer_key import VIEW_ACTION, ViewerKey
from geoloc_studio.app.session import Change, JobView
from geoloc_studio.app.widgets.jobs_panel import JobsPanel


class JobsPane(ViewerKey, Pane):
    ACTIONS = [
        Action("ctrl+x,delete,backspace", "cancel_job", "Cancel the selected map build", "Jobs", False,
               "ctrl+x / delete"),
        Action("B", "build_all_on_cluster", "Build every visual segment as tasks on a local dask cluster", "Jobs",
               False, "shift+b"),
        Action("N", "forecast_on_cluster('network')", "Forecast the project's network table (forecast-network) on "
               "a local dask cluster", "Jobs", False, "shift+n"),
        Action("A", "forecast_on_cluster('region')", "Map the project's region table (availability-map) on a local "
               "dask cluster", "Jobs", False, "shift+a"),
        VIEW_ACTION,
    ]
    WORKER_LABELS = {"submit": "map build", "cluster_builds": "map builds on the cluster",
                     "cluster_forecast": "network / region run on the cluster", **ViewerKey.WORKER_LABELS}

    def __init__(self) -> None:
        super().__init__(id="jobs-pane")
        self.panel = JobsPanel(id="jobs-panel")
        self._queue = None  # geoloc_studio.mapping.jobs.JobQueue, made on the first build
        self._queue_lock = threading.Lock()
        self._posted: dict[int, tuple[float, str]] = {}
        self._timer = None

    def compose(self) -> ComposeResult:
        yield self.panel

    def focus_target(self) -> Widget:
        return self.panel.table

    def show_changes(self, changes: Change) -> None:
        if changes & (Change.JOBS | Change.PROJECT):
            s = self.session
            self.panel.show(sorted(s.jobs.values(), key=lambda j: j.id), s.job_times.elapsed(), s.job_selected)

    # ------------------------------------------------------------------ queueing
    def queue_build(self, segment_id: str, drive: str) -> None:
        self.report("info", f"queueing a map build of {segment_id} from drive {drive}")
        self._submit(self.session.project.root, segment_id, drive)

    @work(thread=True, name="submit", exit_on_error=False)
    def _submit(self, root, segment_id: str, drive: str) -> JobView:
        from geoloc_studio.mapping.build import BuildConfig
        from geoloc_studio.mapping.jobs import JobQueue, MapJob

        with self._queue_lock:
            if self._queue is None:
                self._queue = JobQueue(on_update=self._job_changed)
        job = MapJob(root, segment_id, drive, config=self.session.build_config or BuildConfig())
        self._queue.submit(job)
        self.session.job_objects[job.id] = job
        return self.session.job_view(job, reload=True)

    def action_build_all_on_cluster(self) -> None:
        from geoloc_studio.drives.project_drives import best_drive_for

        s = self.session
        if s.project is None:
            self.notify("open a project first", severity="warning")
            return
        readable = [d.name for d in s.readable_drives()]
        segs = [g for g in s.project.model.segments if g.mode == "visual" and s.build_blocker(g) is None]
        drives = {g.id: best_drive_for(g.id, s.coverage([g]), readable) for g in segs}
        drives = {k: v for k, v in drives.items() if v}
        if not drives:
            self.notify("no visual segment with a readable drive to build from", severity="warning", timeout=6)
            return
        self.report("info", f"building {len(drives)} segment(s) as tasks on a local dask cluster")
        self._cluster_builds(s.project.root, drives)

    @work(thread=True, name="cluster_builds", exit_on_error=False)
    def _cluster_builds(self, root, drives: dict[str, str]) -> None:
        from geoloc_studio.mapping.build import BuildConfig
        from geoloc_studio.mapping.jobs import JobQueue
        from geoloc_studio.scale.builds import ClusterBuildJob, run_cluster_build_job

        with self._queue_lock:
            if self._queue is None:
                self._queue = JobQueue(on_update=self._job_changed)
        job = ClusterBuildJob(root, drives, self.session.build_config or BuildConfig(), id=self._queue.next_id())
        self.session.job_objects[job.id] = job
        run_cluster_build_job(job, self._job_changed)

    def action_forecast_on_cluster(self, kind: str) -> None:
        from geoloc_studio.scale.project_runs import ForecastJob

        s = self.session
        if s.project is None:
            self.notify("open a project first", severity="warning")
            return
        if getattr(s.project.model, kind) is None:
            example = 'path = "roads.osm.pbf"' if kind == "network" else "bbox = [xmin, ymin, xmax, ymax]"
            self.notify(f"{s.project.file.name} has no [{kind}] section (e.g. {example}); save one, then try again",
                        severity="warning", timeout=8)
            return
        if any(isinstance(s.job_objects.get(j.id), ForecastJob) and s.job_objects[j.id].kind == kind
               for j in s.active_jobs()):
            self.notify(f"a {kind} run is already going (Jobs tab, 6)", severity="warning", timeout=5)
            return
        self.report("info", f"running the project's [{kind}] as tasks on a local dask cluster")
        self._cluster_forecast(s.project.root, kind)

    @work(thread=True, name="cluster_forecast", exit_on_error=False)
    def _cluster_forecast(self, root, kind: str) -> None:
        from geoloc_studio.mapping.jobs import JobQueue
        from geoloc_studio.scale.project_runs import ForecastJob, run_forecast_job

        with self._queue_lock:
            if self._queue is None:
                self._queue = JobQueue(on_update=self._job_changed)
        job = ForecastJob(root, kind, id=self._queue.next_id())
        self.session.job_objects[job.id] = job
        run_forecast_job(job, self._job_changed)

    def submit_done(self, view: JobView) -> None:
        self._take(view)

    def _job_changed(self, job) -> None:
        """The queue's callback, in the job's thread: post a copy, at most every 0.25 s while running."""
        now = time.monotonic()
        last = self._posted.get(job.id)
        terminal = job.finished.is_set()
        if not terminal and last is not None and last[1] == job.status and now - last[0] < 0.25:
            return
        self._posted[job.id] = (now, job.status)
        self.post_message(JobUpdated(self.session.job_view(job, reload=terminal)))

    @on(JobUpdated)
    def _job_updated(self, message: JobUpdated) -> None:
        self._take(message.view)

    def _take(self, view: JobView) -> None:
        changes, _, ended = self.session.take_job_view(view)
        if ended:
            self._report_end(view)
        if self._timer is None and self.session.active_jobs():
            self._timer = self.set_interval(1.0, self._tick)
        self.changed(changes)

    def _report_end(self, v: JobView) -> None:
        what = f"map build #{v.id} of {v.segment_id} from {v.drive}"
        if v.status == "done" and not v.numbers:  # a cluster run: its message holds its numbers
            self.report("done", f"job #{v.id} ({v.segment_id} on {v.drive}) done: {v.message}")
        elif v.status == "done":
            n = v.numbers
            mb100 = (f", {n['bytes_per_100m_segment'] / 1e6:.3f} MB/100 m of segment"
                     if n.get("bytes_per_100m_segment") else "")
            rmse = f", residual to GNSS {n['georef_rmse_m']:.3f} m" if isinstance(n.get("georef_rmse_m"), float) else ""
            self.report("done", f"{what} done: {n.get('points', 0):,} points, {n.get('bytes', 0) / 1e6:.2f} MB{mb100}{rmse}")
        elif v.status == "cancelled":
            self.report("warning", f"{what} cancelled")
        else:
            self.report("error", f"{what} failed: {v.error}")

    def _tick(self) -> None:
        from geoloc_studio.project.model import TERMINAL_STATUSES

        s = self.session
        # A job cancelled while queued finishes without a callback: notice it here.
        for job_id, job in s.job_objects.items():
            view = s.jobs.get(job_id)
            if job.finished.is_set() and view is not None and view.status not in TERMINAL_STATUSES:
                self._posted[job_id] = (time.monotonic(), job.status)
                self._final_view(job)
        if not s.active_jobs() and self._timer is not None:
            self._timer.stop()
            self._timer = None
        self.take_changes(Change.JOBS)  # the elapsed column ticks while the tab is shown

    @work(thread=True, name="final_view", exit_on_error=False)
    def _final_view(self, job) -> JobView:
        return self.session.job_view(job, reload=True)

    def final_view_done(self, view: JobView) -> None:
        self._take(view)

    def viewer_segment(self) -> str | None:
        s = self.session
        view = s.jobs.get(s.job_selected) if s.job_selected is not None else None
        return view.segment_id if view is not None else None

    # ------------------------------------------------------------------ choosing, cancelling
    @on(JobChosen)
    def _job_chosen(self, message: JobChosen) -> None:
        if message.job_id != self.session.job_selected:
            self.session.job_selected = message.job_id
            self.take_changes(Change.JOBS)

    def action_cancel_job(self) -> None:
        s = self.session
        job = s.job_objects.get(s.job_selected) if s.job_selected is not None else None
        if job is None or job.finished.is_set():
            self.notify("no queued or running map build selected (Jobs tab, 6)", timeout=3)
            return
        job.cancel()
        self.report("info", f"cancelling map build #{job.id} of {job.segment_id} ...")

    def cancel_all(self) -> None:
        # Builds stop at their next cancel check instead of running on behind a closed app.
        for job in self.session.active_jobs():
            job.cancel()
