"""Messages that workers and widgets post to the app (workers never touch widgets directly)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from textual.message import Message


class ProjectLoaded(Message):
    """The slow parts of a project are ready: route samples, the DSM overview, a cached forecast."""

    def __init__(self, data: Any):
        super().__init__()
        self.data = data


class ChecksDone(Message):
    def __init__(self, problems: list[Any], error: str | None = None):
        super().__init__()
        self.problems = problems
        self.error = error


class ForecastProgress(Message):
    def __init__(self, fraction: float, text: str):
        super().__init__()
        self.fraction = fraction
        self.text = text


class ForecastFinished(Message):
    def __init__(self, result: Any, elapsed_s: float):
        super().__init__()
        self.result = result
        self.elapsed_s = elapsed_s


class ForecastFailed(Message):
    def __init__(self, error: str, cancelled: bool = False):
        super().__init__()
        self.error = error
        self.cancelled = cancelled


class CursorMoved(Message):
    """The route cursor moved (to sample ``index``)."""

    def __init__(self, index: int):
        super().__init__()
        self.index = index


class SettingsEdited(Message):
    """A forecast setting field holds a new valid value."""

    def __init__(self, settings: Any, field: str):
        super().__init__()
        self.settings = settings
        self.field = field


class EpochChosen(Message):
    """The time scrubber was clicked at epoch ``index``."""

    def __init__(self, index: int):
        super().__init__()
        self.index = index


class SegmentChosen(Message):
    """The user picked a segment in the table; ``goto`` also moves the cursor to its start."""

    def __init__(self, segment_id: str, goto: bool = False):
        super().__init__()
        self.segment_id = segment_id
        self.goto = goto


class DrivesProgress(Message):
    def __init__(self, fraction: float, text: str):
        super().__init__()
        self.fraction = fraction
        self.text = text


class DrivesLoaded(Message):
    """The project's drives were read (``drives``: ProjectDrive list), or reading failed (``error``)."""

    def __init__(self, drives: list[Any], error: str | None = None, select: str | None = None):
        super().__init__()
        self.drives = drives
        self.error = error
        self.select = select  # the drive to pick (one just added)


class DriveAdded(Message):
    def __init__(self, entry: Any, info: Any):
        super().__init__()
        self.entry = entry
        self.info = info


class DriveChosen(Message):
    """The user picked a drive in the Drives table."""

    def __init__(self, name: str):
        super().__init__()
        self.name = name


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


class JobUpdated(Message):
    def __init__(self, view: JobView):
        super().__init__()
        self.view = view


class JobChosen(Message):
    """The user picked a job in the Jobs table."""

    def __init__(self, job_id: int):
        super().__init__()
        self.job_id = job_id
