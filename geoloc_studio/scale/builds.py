"""Map builds of many segments as tasks on a dask.distributed cluster.

Each task runs the existing build job (:func:`geoloc_studio.mapping.jobs.run_job`: every stage,
resuming in the segment's own workspace under the project cache, the pack written to
``PROJECT/maps/<segment>``) on a worker; the workers must see the project folder (local disk
for a ``LocalCluster``, shared storage for a remote one). Only the driver writes
``project.toml`` (``map_builds``: queued when submitted, then done / failed per segment), so
builds in many processes never interleave its rewrites. A failed build, or a lost worker, is
reported for its segment and the others go on.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from geoloc_studio.scale.cluster import ClusterJob, run_cluster_job


@dataclass
class BuildOutcome:
    """What the driver learns of one segment's build."""

    segment_id: str
    status: str  # done / failed / cancelled
    error: str | None = None
    map_pack: str | None = None  # relative to the project
    stats: dict = field(default_factory=dict)
    describe: str = ""
    uncertainty: list[str] = field(default_factory=list)
    stages: str = ""
    log_path: str | None = None  # relative to the project


def build_task(project_root: str, segment_id: str, drive: str, config, geoid_height_m, antenna_above_camera_m,
               ) -> BuildOutcome:
    """Run on a worker: one segment's build job, project.toml left to the driver."""
    from geoloc_studio.mapping.jobs import MapJob, run_job
    from geoloc_studio.project import Project

    job = run_job(MapJob(Path(project_root), segment_id, drive, config, geoid_height_m, antenna_above_camera_m),
                  record=None)
    project = Project.load(project_root)
    out = BuildOutcome(segment_id, job.status, job.error,
                       log_path=project.relative(job.log_path) if job.log_path else None)
    if job.status == "done":
        r = job.result
        out.map_pack = project.relative(project.root / "maps" / segment_id)
        out.stats = {k: v for k, v in r.pack.stats().items() if isinstance(v, (int, float, str))}
        out.describe = r.pack.describe()
        out.uncertainty = list(r.pack.describe_uncertainty())
        out.stages = r.describe_stages()
    return out


def build_maps_on_cluster(project_root, segments: list[str], drive: str | dict[str, str], config, *,
                          geoid_height_m=None,
                          antenna_above_camera_m=None, workers: int | None = None, scheduler: str | None = None,
                          progress: Callable | None = None, cancel=None) -> list[BuildOutcome]:
    """Build every segment of ``segments`` from ``drive`` (one, or one per segment), one cluster
    task each; outcomes in order.

    ``progress`` gets the run's :class:`geoloc_studio.scale.cluster.TileProgress` (segments done /
    total, rate, ETA) after each build.
    """
    from geoloc_studio.mapping.jobs import pack_path_for, record_build, workspace_for
    from geoloc_studio.project import Project
    from geoloc_studio.scale.cluster import open_client, run_tasks

    project = Project.load(project_root)
    root = project.root
    drive_of = drive if isinstance(drive, dict) else dict.fromkeys(segments, drive)
    for s in segments:  # names checked before anything is submitted
        workspace_for(project, s, drive_of[s])
        pack_path_for(project, s)
    outcomes: dict[str, BuildOutcome] = {}

    def done(name: str, out: BuildOutcome) -> None:
        outcomes[name] = out
        record_build(root, name, drive_of[name], out.status, out.map_pack,
                     out.stats if out.status == "done" else {"error": (out.error or "")[:300]})

    def failed(name: str, exc: BaseException) -> None:  # the task itself died: a lost worker, say
        done(name, BuildOutcome(name, "failed", f"{type(exc).__name__}: {exc}"))

    with open_client(workers, scheduler) as client:
        for s in segments:
            record_build(root, s, drive_of[s], "queued")
        run_tasks(client, build_task,
                  {s: (str(root), s, drive_of[s], config, geoid_height_m, antenna_above_camera_m) for s in segments},
                  on_result=done, on_error=failed, progress=progress, cancel=cancel)
    return [outcomes[s] for s in segments]


@dataclass
class ClusterBuildJob(ClusterJob):
    """Builds of many segments on a cluster as one job (message: segments done / total, rate, ETA)."""

    project_root: Path
    drives: dict[str, str]  # segment id -> drive
    config: object
    outcomes: list[BuildOutcome] = field(default_factory=list)

    @property
    def segment_id(self) -> str:
        return f"{len(self.drives)} segment(s) on {self.scheduler or 'a local cluster'}"

    @property
    def drive(self) -> str:
        return ", ".join(sorted(set(self.drives.values())))


def run_cluster_build_job(job: ClusterBuildJob, on_update: Callable | None = None) -> ClusterBuildJob:
    """Run ``job`` in this thread, telling ``on_update(job)`` after every segment."""

    def work(progress) -> None:
        job.outcomes = build_maps_on_cluster(job.project_root, list(job.drives), job.drives, job.config,
                                             workers=job.workers, scheduler=job.scheduler, progress=progress,
                                             cancel=job.cancel_event)

    def finish() -> None:
        bad = [o for o in job.outcomes if o.status != "done"]
        job.status = "failed" if bad else "done"
        job.message = f"{len(job.outcomes) - len(bad)} of {len(job.outcomes)} segment(s) built"
        if bad:
            job.error = job.message + "; " + "; ".join(f"{o.segment_id}: {o.error}" for o in bad)

    return run_cluster_job(job, "segments", work, finish, on_update)
