"""A dask.distributed cluster for the network and region commands, and tasks run on it with progress.

Workers have one thread each: the numba horizon kernel and numpy already use the core they run
on, and one thread per process keeps a task's memory and speed predictable. Task functions are
plain module-level functions of picklable arguments; each reads its own DSM window, so no DSM
goes through the scheduler.
"""

from __future__ import annotations

import contextlib
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from geoloc_studio.errors import GeolocError

#: Seconds to wait for an existing scheduler before saying it is unreachable.
CONNECT_TIMEOUT_S = 10.0


class ClusterError(GeolocError):
    """The cluster cannot be reached or started."""


@dataclass
class TileProgress:
    """Where a cluster run stands: tasks done of total (with those an earlier run did), and its pace."""

    done: int
    total: int
    elapsed_s: float
    skipped: int = 0  # already done by an earlier run

    @property
    def rate_per_s(self) -> float:
        computed = self.done - self.skipped
        return computed / self.elapsed_s if self.elapsed_s > 0 else 0.0

    @property
    def eta_s(self) -> float:
        rate = self.rate_per_s
        return (self.total - self.done) / rate if rate > 0 else float("inf")

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total else 1.0

    def text(self, unit: str = "tiles") -> str:
        eta = f"{self.eta_s:.0f} s" if self.eta_s != float("inf") else "?"
        return (f"{self.done}/{self.total} {unit} ({100.0 * self.done / max(self.total, 1):.0f} %), "
                f"{self.rate_per_s * 60:.1f} {unit}/min, ETA {eta}")


def job_progress(progress, unit: str = "tiles") -> Callable[[TileProgress], None] | None:
    """A run's progress told to a job's ``progress(fraction, message)`` (:mod:`geoloc_studio.progress`):
    the message is :meth:`TileProgress.text` (done / total, rate, ETA), what the app's Jobs tab shows."""
    from geoloc_studio.progress import report

    if progress is None:
        return None
    return lambda p: report(progress, p.fraction, p.text(unit))


@dataclass(kw_only=True)
class ClusterJob:
    """A cluster run as one job of the app's Jobs tab, in the vocabulary of
    :class:`geoloc_studio.mapping.jobs.MapJob`: status, fraction, message (done / total, rate,
    ETA), error, cancel. Subclasses say what runs (:func:`run_cluster_job` runs it)."""

    workers: int | None = None
    scheduler: str | None = None
    id: int = 0
    status: str = "queued"
    fraction: float = 0.0
    message: str = ""
    error: str | None = None
    result: None = None  # no single map pack
    log_path: Path | None = None
    cancel_event: threading.Event = field(default_factory=threading.Event)
    finished: threading.Event = field(default_factory=threading.Event)

    def cancel(self) -> None:
        self.cancel_event.set()


def run_cluster_job(job: ClusterJob, unit: str, work: Callable, finish: Callable[[], None],
                    on_update: Callable | None = None, cancelled_hint: str = "") -> ClusterJob:
    """Run ``work(progress)`` for ``job`` in this thread, telling ``on_update(job)`` after every
    task; ``finish()`` sets the status and message of a run that returned. A cancel, an input
    error and a failing cluster each end the job with their own status and error."""
    from geoloc_studio.errors import CancelledError

    update = on_update or (lambda _j: None)

    def progress(fraction: float, message: str) -> None:
        job.fraction, job.message = fraction, message
        update(job)

    job.status, job.message = "running", "starting the cluster"
    update(job)
    try:
        work(job_progress(progress, unit))
    except CancelledError as exc:
        job.status, job.error = "cancelled", f"{exc}{cancelled_hint}"
    except GeolocError as exc:
        job.status, job.error = "failed", str(exc)
    except Exception as exc:  # noqa: BLE001 -- the cluster itself failed (e.g. a worker could not start): say so
        job.status, job.error = "failed", f"{type(exc).__name__}: {exc}"
    else:
        finish()
    if job.status == "done":
        job.fraction = 1.0
    job.finished.set()
    update(job)
    return job


def _usage() -> tuple[float, float]:
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime, r.ru_maxrss / 1024.0


def worker_usage(client) -> dict[str, tuple[float, float]]:
    """(CPU seconds so far, peak RSS in MB) of every worker process."""
    return client.run(_usage)


def _one_thread_numba() -> None:
    """Run on every worker: the numba kernels use the worker's single thread."""
    import numba

    numba.set_num_threads(1)


def _start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker with a real stderr.

    The tracker is spawned with ``sys.stderr.fileno()``; inside a Textual app that is a capture
    object whose fileno is -1, and every worker process then fails to start ("bad value(s) in
    fds_to_keep"). Started once with the process's own stderr, it is reused by every spawn.
    """
    import sys
    from multiprocessing import resource_tracker

    try:
        ok = sys.stderr is not None and sys.stderr.fileno() >= 0
    except (OSError, ValueError, AttributeError):
        ok = False
    if ok or sys.__stderr__ is None:
        return
    saved = sys.stderr
    sys.stderr = sys.__stderr__
    try:
        resource_tracker.ensure_running()
    finally:
        sys.stderr = saved


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None) -> Iterator:
    """A ``distributed.Client``: on ``scheduler`` (``tcp://HOST:PORT``) if given, else on a new
    ``LocalCluster`` of ``workers`` one-thread worker processes (default: one per core).

    An unreachable scheduler raises :class:`ClusterError` after ``CONNECT_TIMEOUT_S``.
    """
    import os

    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"cannot reach the dask scheduler at {scheduler} within {CONNECT_TIMEOUT_S:g} s "
                               f"({type(exc).__name__}: {exc}); start one with `dask scheduler` and workers with "
                               f"`dask worker {scheduler} --nthreads 1`, or leave out --scheduler") from None
        try:
            if not client.scheduler_info().get("workers"):
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S * 3)
        except TimeoutError:
            client.close()
            raise ClusterError(f"the dask scheduler at {scheduler} has no workers; start some with "
                               f"`dask worker {scheduler} --nthreads 1`") from None
        try:
            client.run(_one_thread_numba)
            yield client
        finally:
            client.close()
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise ClusterError(f"--workers must be >= 1, not {n}")
    _start_resource_tracker()
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                      scheduler_kwargs={"dashboard": False}, host="127.0.0.1", silence_logs=40) as cluster, Client(cluster) as client:
        client.run(_one_thread_numba)
        yield client


def run_tasks(client, fn: Callable, tasks: dict[str, tuple], *, on_result: Callable[[str, object], None],
              skipped: int = 0, progress: Callable[[TileProgress], None] | None = None,
              shared: dict | None = None, on_error: Callable[[str, BaseException], None] | None = None,
              cancel=None) -> None:
    """Submit ``fn(*args, **shared)`` for every ``name: args`` of ``tasks`` and hand each result to
    ``on_result(name, result)`` as it completes; ``progress`` is told after each.

    ``shared`` values (e.g. satellite positions) are scattered to the workers once, not per task.
    A task's exception (a lost worker too) goes to ``on_error(name, exc)`` and the other tasks
    go on; without ``on_error`` it is raised here after the other tasks are cancelled, and the
    results already handed over stay (that is what makes a run resumable). ``cancel``
    (a ``threading.Event``) stops the run between results with ``CancelledError``.
    """
    from distributed import as_completed

    from geoloc_studio.progress import check_cancel

    total = len(tasks) + skipped
    kwargs = {key: client.scatter(value, broadcast=True, hash=False) for key, value in (shared or {}).items()}
    t0 = time.perf_counter()
    run = uuid.uuid4().hex[:8]  # readable, unique task keys on a shared scheduler
    futures = {client.submit(fn, *args, **kwargs, key=f"{getattr(fn, '__name__', 'task')}-{name}-{run}",
                             pure=False): name for name, args in tasks.items()}
    done = skipped
    if progress is not None:
        progress(TileProgress(done, total, 0.0, skipped))
    try:
        for fut in as_completed(futures):
            check_cancel(cancel, "cluster run")
            if on_error is not None and fut.status == "error":
                on_error(futures[fut], fut.exception())
            else:
                on_result(futures[fut], fut.result())
            done += 1
            fut.release()
            if progress is not None:
                progress(TileProgress(done, total, time.perf_counter() - t0, skipped))
    except BaseException:
        client.cancel(list(futures))
        raise
