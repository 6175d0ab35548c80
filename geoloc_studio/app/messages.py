"""Messages that workers and widgets post to the app (workers never touch widgets directly)."""

from __future__ import annotations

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
