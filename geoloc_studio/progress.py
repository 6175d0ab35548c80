"""How long jobs report progress and notice a cancel request: one callback type, one check.

A job takes ``progress: Progress | None`` and ``cancel: threading.Event | None``; the app
passes a callback that posts a message and an event its Cancel button sets, the CLI a printer
and no event (Ctrl-C interrupts it).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from geoloc_studio.errors import CancelledError

#: ``progress(fraction in [0, 1], message)``.
Progress = Callable[[float, str], None]


def check_cancel(cancel: threading.Event | None, what: str) -> None:
    """Raise `CancelledError` ("<what>: cancelled") when the user asked to stop."""
    if cancel is not None and cancel.is_set():
        raise CancelledError(f"{what}: cancelled")


def report(progress: Progress | None, fraction: float, message: str) -> None:
    """Call ``progress`` (if any) with ``fraction`` clipped to [0, 1]."""
    if progress is not None:
        progress(min(max(fraction, 0.0), 1.0), message)


def sub_progress(progress: Progress | None, lo: float, hi: float) -> Progress | None:
    """A callback for one step of a job, mapping its [0, 1] onto the job's [lo, hi]."""
    if progress is None:
        return None
    return lambda fraction, message: progress(lo + (hi - lo) * fraction, message)
