"""Map build jobs: a queue worked by one thread (the builds share few cores), each job with
stages, progress, a log file under the project cache, cancel, and its result recorded in the
project's ``map_builds``."""

from __future__ import annotations

import dataclasses
import datetime as dt
import itertools
import queue
import threading
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from geoloc_studio.errors import CancelledError, GeolocError, InputError
from geoloc_studio.mapping.build import BuildConfig, BuildInputs, BuildResult, build_map
from geoloc_studio.project.model import JobStatus

_PROJECT_LOCK = threading.Lock()


def project_file_lock() -> threading.Lock:
    """The lock :func:`record_build` holds while it rewrites ``project.toml``: hold it to write the
    file from another thread of this process (e.g. an app saving its edits) without interleaving."""
    return _PROJECT_LOCK


def workspace_for(project, segment_id: str, drive: str) -> Path:
    """The build's work folder, proved inside the project's cache (names come from a user's file)."""
    from geoloc_studio.fsutil import inside
    from geoloc_studio.project.model import check_name

    _names(segment_id, drive, check_name)
    return inside(project.cache_dir, "mapping", f"{segment_id}--{drive}")


def pack_path_for(project, segment_id: str) -> Path:
    """``PROJECT/maps/<segment>``, proved inside the project."""
    from geoloc_studio.fsutil import inside
    from geoloc_studio.project.model import check_name

    _names(segment_id, None, check_name)
    return inside(project.root, "maps", segment_id)


def _names(segment_id: str, drive: str | None, check) -> None:
    for what, value in (("segment id", segment_id), ("drive name", drive)):
        if value is None:
            continue
        try:
            check(value)
        except ValueError as exc:
            raise InputError(f"{what} {value!r}: {exc}") from None


def record_build(project_root: Path, segment_id: str, drive: str, status: str, map_pack: str | None = None,
                 stats: dict | None = None) -> None:
    """Set the ``map_builds`` row of (segment, drive) in the project file (reloaded first, so
    edits made meanwhile are kept)."""
    from geoloc_studio.forecast.start_screen import keep_start_screen
    from geoloc_studio.project import MapBuild, Project

    with _PROJECT_LOCK:
        project = Project.load(project_root)
        rows = [b for b in project.model.map_builds if not (b.segment_id == segment_id and b.drive == drive)]
        rows.append(MapBuild(segment_id=segment_id, drive=drive, status=status, map_pack=map_pack,
                             stats={k: v for k, v in (stats or {}).items() if isinstance(v, (int, float, str))}))
        project.model.map_builds = rows
        project.save()
    # The app's next start draws the saved project's screen at once (the storage row counts the
    # builds); outside the lock, which an app's save waits for, as it hashes every input file.
    keep_start_screen(project)


def build_inputs(project, segment_id: str, drive: str, geoid_height_m: float | None = None,
                 margin_m: float | None = None) -> BuildInputs:
    """BuildInputs of one project segment from one project drive (the drive read lazily).

    ``geoid_height_m`` defaults to the project's ``mapping.geoid_height_m``.
    """
    import numpy as np

    from geoloc_studio.mapping.source import drive_source, read_drive, read_odometry
    from geoloc_studio.route import load_project_route

    try:
        seg = project.model.segment(segment_id)
        drv = project.model.drive(drive)
    except KeyError as exc:
        raise InputError(f"{project.file}: {exc.args[0]}", project.file) from None
    route = load_project_route(project)
    source = drive_source(project, drive)
    path = project.resolve(drv.path)
    crs = project.model.crs
    if geoid_height_m is None:
        geoid_height_m = project.model.mapping.geoid_height_m
    source = {**source, "geoid_height_m": float(geoid_height_m)}
    ground, ground_source = None, ""
    load_walls, walls_source = None, ""  # walls need the DTM: the DSM alone cannot say what is ground
    if project.model.inputs.dtm:
        from geoloc_studio.fsutil import sha256_file
        from geoloc_studio.terrain import open_dsm

        dtm_path = project.resolve(project.model.inputs.dtm)
        lo, hi = np.min([route.x_m, route.y_m], axis=1), np.max([route.x_m, route.y_m], axis=1)
        window = open_dsm([dtm_path], crs, kind="DTM").read((lo[0] - 100, lo[1] - 100, hi[0] + 100, hi[1] + 100))
        ground, ground_source = window.sample, f"dtm {sha256_file(dtm_path)}"
        dsm_paths = [project.resolve(p) for p in project.model.inputs.dsm]
        load_walls = partial(segment_walls, dsm_paths, dtm_path, crs, route, seg.start_m, seg.end_m,
                             project.model.forecast.margin_m if margin_m is None else margin_m)
        walls_source = "dsm " + " ".join(sha256_file(p) for p in dsm_paths)
    return BuildInputs(
        segment_id=seg.id, start_m=seg.start_m, end_m=seg.end_m,
        margin_m=project.model.forecast.margin_m if margin_m is None else margin_m,
        crs=crs, route_xy_m=np.column_stack([route.x_m, route.y_m]), route_chainage_m=np.asarray(route.chainage_m),
        source_drive=source, load_drive=lambda: read_drive(path, crs, drv.topics or None, geoid_height_m),
        ground_m=ground, ground_source=ground_source, load_walls=load_walls, walls_source=walls_source,
        load_odometry=lambda: read_odometry(path, drv.topics or None),
        odometry_source=f"odometry topic {(drv.topics or {}).get('odometry')!r}",
    )


def segment_walls(dsm_paths, dtm_path, crs, route, start_m: float, end_m: float, margin_m: float,
                  reach_m: float = 60.0):
    """The :class:`~geoloc_studio.terrain.walls.WallField` around a segment (plus margin) of the route."""
    import numpy as np

    from geoloc_studio.terrain import open_dsm
    from geoloc_studio.terrain.walls import wall_field

    ch = np.asarray(route.chainage_m)
    lo_m, hi_m = start_m - margin_m - reach_m, end_m + margin_m + reach_m
    sel = (ch >= lo_m) & (ch <= hi_m)
    x = np.concatenate([np.asarray(route.x_m)[sel], np.interp([lo_m, hi_m], ch, route.x_m)])
    y = np.concatenate([np.asarray(route.y_m)[sel], np.interp([lo_m, hi_m], ch, route.y_m)])
    bounds = (x.min() - reach_m, y.min() - reach_m, x.max() + reach_m, y.max() + reach_m)
    with open_dsm(dsm_paths, crs) as dsm, open_dsm([dtm_path], crs, kind="DTM") as dtm:
        surface, ground = dsm.read(bounds), dtm.read(bounds)
    # the DTM may lie on another grid: take its height at every DSM cell centre
    rows, cols = surface.z_m.shape
    cc, rr = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    xs, ys = surface.transform * (cc, rr)
    return wall_field(surface, ground.sample(xs, ys))


@dataclass
class MapJob:
    """One segment built from one drive of a project."""

    project_root: Path
    segment_id: str
    drive: str
    config: BuildConfig = field(default_factory=BuildConfig)
    geoid_height_m: float | None = None  # None: the project's mapping.geoid_height_m
    antenna_above_camera_m: float | None = None  # None: the project's mapping.antenna_above_camera_m
    id: int = 0
    status: JobStatus = "queued"
    fraction: float = 0.0
    message: str = ""
    error: str | None = None
    result: BuildResult | None = None
    log_path: Path | None = None
    cancel_event: threading.Event = field(default_factory=threading.Event)
    finished: threading.Event = field(default_factory=threading.Event)

    def cancel(self) -> None:
        self.cancel_event.set()


def run_job(job: MapJob, on_update: Callable[[MapJob], None] | None = None,
            record: Callable[..., None] | None = record_build) -> MapJob:
    """Run one job to completion in this thread (what the queue worker does).

    ``record`` writes the job's ``map_builds`` rows; ``None`` leaves project.toml to the caller
    (a cluster task: the driver alone writes the file).
    """
    from geoloc_studio.project import Project

    update = on_update or (lambda _j: None)
    record = record or (lambda *_a, **_k: None)
    project = Project.load(job.project_root)
    ws = workspace_for(project, job.segment_id, job.drive)
    ws.mkdir(parents=True, exist_ok=True)
    job.log_path = ws / "build.log"
    pack = pack_path_for(project, job.segment_id)
    with open(job.log_path, "a", encoding="utf-8") as log:
        def say(msg: str) -> None:
            log.write(f"{dt.datetime.now(dt.UTC).isoformat(timespec='seconds')} {msg}\n")
            log.flush()

        def progress(frac: float, msg: str) -> None:
            job.fraction, job.message = frac, msg
            update(job)

        job.status = "running"
        update(job)
        say(f"build {job.segment_id} from drive {job.drive}: started")
        record(project.root, job.segment_id, job.drive, "running")
        try:
            inputs = build_inputs(project, job.segment_id, job.drive, job.geoid_height_m)
            lever = job.antenna_above_camera_m
            lever = project.model.mapping.antenna_above_camera_m if lever is None else lever
            offset_s = project.model.mapping.gnss_time_offset_s
            config = dataclasses.replace(
                job.config, georef=dataclasses.replace(job.config.georef, antenna_above_camera_m=lever,
                                                       gnss_time_offset_s=offset_s,
                                                       use_odometry=job.config.georef.use_odometry
                                                       and project.model.mapping.use_odometry),
                keyframes=dataclasses.replace(job.config.keyframes, gnss_time_offset_s=offset_s))
            job.result = build_map(inputs, ws, pack, config, progress, job.cancel_event, say)
        except CancelledError as exc:
            job.status, job.error = "cancelled", str(exc)
        except GeolocError as exc:
            job.status, job.error = "failed", str(exc)
        except Exception as exc:  # noqa: BLE001 -- recorded for the user; the traceback goes to the log
            job.status, job.error = "failed", f"{type(exc).__name__}: {exc}"
            say(traceback.format_exc())
        else:
            job.status = "done"
        if job.status == "done":
            stats = job.result.pack.stats()
            record(project.root, job.segment_id, job.drive, "done", project.relative(pack), stats)
            say(f"done: {stats}")
        else:
            record(project.root, job.segment_id, job.drive, job.status, None, {"error": job.error[:300]})
            say(f"{job.status}: {job.error}")
    job.fraction = 1.0 if job.status == "done" else job.fraction
    job.finished.set()
    update(job)
    return job


class JobQueue:
    """Jobs run one after another on a worker thread; submit, cancel, wait."""

    def __init__(self, on_update: Callable[[MapJob], None] | None = None):
        self.jobs: list[MapJob] = []
        self._queue: queue.Queue[MapJob | None] = queue.Queue()
        self._ids = itertools.count(1)
        self._on_update = on_update
        self._worker = threading.Thread(target=self._work, name="map-build-jobs", daemon=True)
        self._worker.start()

    def next_id(self) -> int:
        """A job id no job of this queue has (for jobs run elsewhere but shown beside these)."""
        return next(self._ids)

    def submit(self, job: MapJob) -> MapJob:
        if job.id == 0:
            job.id = next(self._ids)
        self.jobs.append(job)
        from geoloc_studio.project import Project

        record_build(Project.load(job.project_root).root, job.segment_id, job.drive, "queued")
        self._queue.put(job)
        return job

    def cancel(self, job_id: int) -> None:
        for job in self.jobs:
            if job.id == job_id:
                job.cancel()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until every submitted job has finished; False on timeout."""
        return all(job.finished.wait(timeout_s) for job in list(self.jobs))

    def close(self) -> None:
        self._queue.put(None)
        self._worker.join()

    def _work(self) -> None:
        while (job := self._queue.get()) is not None:
            if job.cancel_event.is_set():
                job.status, job.error = "cancelled", "cancelled before it started"
                record_build(job.project_root, job.segment_id, job.drive, "cancelled", None, {"error": job.error})
                job.finished.set()
                continue
            run_job(job, self._on_update)
