"""Typed messages between the studio's parts (workers and widgets never reach across the screen).

Widgets post what the user asked for (``CursorMoved``, ``SegmentChosen``, ...); they bubble to the
app, which applies them to the session. Panes post :class:`Changed` after changing the session
themselves, and :class:`BuildRequested` to hand a map build to the Jobs pane.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from textual.message import Message

from geoloc_studio.app.changes import Change

if TYPE_CHECKING:  # the app's first screen imports this module before the session's numpy and the project model
    from geoloc_studio.app.session import JobView


class ForecastProgress(Message):
    """How far the forecast run by ``worker`` got (the handler drops what a finished run posted)."""

    def __init__(self, worker: Any, fraction: float, text: str):
        super().__init__()
        self.worker = worker
        self.fraction = fraction
        self.text = text


class TabShown(Message):
    """Tab ``tab`` is now the one shown (posted by the main screen's ``TabSwitcher``, for the first tab too)."""

    def __init__(self, tab: str):
        super().__init__()
        self.tab = tab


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
    """How far the drives read run by ``worker`` got (the handler drops what an old read posted)."""

    def __init__(self, worker: Any, fraction: float, text: str):
        super().__init__()
        self.worker = worker
        self.fraction = fraction
        self.text = text


class DriveChosen(Message):
    """The user picked a drive in the Drives table."""

    def __init__(self, name: str):
        super().__init__()
        self.name = name


class JobUpdated(Message):
    def __init__(self, view: JobView):
        super().__init__()
        self.view = view


class JobChosen(Message):
    """The user picked a job in the Jobs table."""

    def __init__(self, job_id: int):
        super().__init__()
        self.job_id = job_id


class Changed(Message):
    """A pane changed the session (``changes`` says what); ``label`` is logged when given."""

    def __init__(self, changes: Change, label: str = ""):
        super().__init__()
        self.changes = changes
        self.label = label


class BuildRequested(Message):
    """Queue a map build of ``segment_id`` from ``drive`` (the Jobs pane runs it)."""

    def __init__(self, segment_id: str, drive: str):
        super().__init__()
        self.segment_id = segment_id
        self.drive = drive
