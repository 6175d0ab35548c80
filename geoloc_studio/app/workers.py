"""One way every worker ends (its result goes to ``<name>_done``, its error to the log), and one way
an action's error is shown (:func:`reported`).

A worker is a plain function that returns its result or raises; it never reports. Declare it with
``@work(thread=True, name="forecast", exit_on_error=False)`` on a :class:`WorkerOutcomes` node
and write ``forecast_done(self, result)``; optionally ``forecast_failed(self, text, cancelled)``
(called after the error is logged, e.g. to reset a progress bar).
"""

from __future__ import annotations

import contextlib
import traceback

from textual.worker import Worker, WorkerState

from geoloc_studio.errors import CancelledError, GeolocError


def posted_by_current(worker: Worker, current: Worker | None) -> bool:
    """Whether a message ``worker`` posted comes from ``current``, the run still under way: a
    cancelled thread worker turns CANCELLED at once while its thread runs on to its next cancel
    check, so what it posts meanwhile (or a replaced run's posts) lands after its end was shown."""
    return worker is current and not worker.is_cancelled and worker.is_running


def describe_error(exc: BaseException) -> tuple[str, str]:
    """(one line for the user, the traceback for the log: empty for our own, expected errors)."""
    if isinstance(exc, GeolocError):
        return str(exc), ""
    detail = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    return f"{type(exc).__name__}: {exc}", detail


@contextlib.contextmanager
def reported(node, what: str):
    """Run an action's body; its error becomes a log entry and a notification, never a traceback."""
    try:
        yield
    except Exception as exc:  # noqa: BLE001 - the UI must survive any bug in an action
        text, detail = describe_error(exc)
        node.report("error", text if isinstance(exc, GeolocError) else f"{what} failed: {text}", detail=detail)


class WorkerOutcomes:
    """Mixin for the app and the panes: the one handler of their workers' state changes."""

    # How the log names a worker's failure ("forecast failed: ...").
    WORKER_LABELS: dict[str, str] = {}

    def report(self, level: str, text: str, *, detail: str = "", notify: bool = True) -> None:
        raise NotImplementedError

    def on_worker_state_changed(self, event: Worker.StateChanged) -> None:
        worker = event.worker
        if not worker.name or event.state not in (WorkerState.SUCCESS, WorkerState.ERROR, WorkerState.CANCELLED):
            return
        if event.state == WorkerState.SUCCESS:
            handler = getattr(self, f"{worker.name}_done", None)
            if handler is not None:
                handler(worker.result)
            return
        failed = getattr(self, f"{worker.name}_failed", None)
        if event.state == WorkerState.CANCELLED or isinstance(worker.error, CancelledError):
            if failed is not None:
                failed("cancelled", True)
            return
        text, detail = describe_error(worker.error)
        what = self.WORKER_LABELS.get(worker.name, worker.name)
        self.report("error", f"{what}: {text}", detail=detail)
        if failed is not None:
            failed(text, False)
