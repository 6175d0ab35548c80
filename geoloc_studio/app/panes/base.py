"""What every pane is: one tab's widgets, keys, handlers and workers, over the shared session."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

from textual.containers import Vertical
from textual.widget import Widget

from geoloc_studio.app.actions import Action, bindings
from geoloc_studio.app.messages import Changed
from geoloc_studio.app.session import Change, Session
from geoloc_studio.app.widgets import css_beside
from geoloc_studio.app.workers import WorkerOutcomes

if TYPE_CHECKING:
    from geoloc_studio.app.studio import GeolocApp


class Pane(WorkerOutcomes, Vertical):
    """A tab of the studio. Subclasses set the class variables and override :meth:`show_changes`.

    ``ACTIONS`` become the pane's bindings (active while the focus is inside the pane), its rows
    in the help screen and its commands in the palette. Keys inherited from a base pane class
    (the route cursor) are bound too.
    """

    # From the pane's row in ``app.panes.TABS``:
    TAB: ClassVar[str] = ""  # the tab's id
    KEY: ClassVar[str] = ""  # the digit that shows the tab
    LABEL: ClassVar[str] = ""  # the tab's label (the key is added)
    TITLE: ClassVar[str] = ""  # "Show <TITLE>" in the help and the palette
    ACTIONS: ClassVar[list[Action]] = []

    def __init_subclass__(cls, **kwargs) -> None:
        from geoloc_studio.app.panes import tab_of

        tab = tab_of(cls.__module__, cls.__name__)
        if tab is not None:
            cls.TAB, cls.KEY, cls.LABEL, cls.TITLE = tab.TAB, tab.KEY, tab.LABEL, tab.TITLE
        cls.BINDINGS = bindings(cls.__dict__.get("ACTIONS", []))
        if "DEFAULT_CSS" not in cls.__dict__:
            module = __import__(cls.__module__, fromlist=["__file__"])
            cls.DEFAULT_CSS = css_beside(module.__file__)
        super().__init_subclass__(**kwargs)

    @classmethod
    def actions(cls) -> list[Action]:
        """The pane's keys, its base classes' first."""
        out: list[Action] = []
        for base in reversed(cls.__mro__):
            out += [a for a in base.__dict__.get("ACTIONS", []) if a not in out]
        return out

    @property
    def studio(self) -> GeolocApp:
        return self.app  # type: ignore[return-value]

    _session: Session | None = None

    @property
    def session(self) -> Session:
        # Kept on first use (in the UI thread): job threads read it where ``self.app`` is not set.
        if self._session is None:
            self._session = self.studio.session
        return self._session

    def report(self, level: str, text: str, *, detail: str = "", notify: bool = True) -> None:
        self.studio.report(level, text, detail=detail, notify=notify)

    def changed(self, changes: Change, label: str = "") -> None:
        """Tell the app (and so every pane) that this pane changed the session."""
        if changes or label:
            self.post_message(Changed(changes, label))

    _pending: Change = Change.NONE  # what changed while it was hidden

    def take_changes(self, changes: Change) -> None:
        """Redraw for ``changes`` now if the pane is shown, else when it is next shown (a hidden
        pane redrawing on every cursor move cost the shown one its speed)."""
        if self.display_shown:
            self.show_changes(changes | self._pending)
            self._pending = Change.NONE
        else:
            self._pending |= changes

    @property
    def display_shown(self) -> bool:
        """The pane's tab is the active one."""
        parent = self.parent  # the TabPane, which the TabSwitcher shows and hides
        return parent is not None and parent.display

    def reveal(self) -> None:
        """The pane's tab was shown: redraw what changed while it was hidden."""
        changes, self._pending = self._pending, Change.NONE
        if changes:
            self.show_changes(changes)

    def focus_target(self) -> Widget | None:
        """The widget that takes the keys when the tab is shown (None: no focus)."""
        return None

    def show_changes(self, changes: Change) -> None:
        """Redraw what depends on ``changes`` (``Change.PROJECT``: everything)."""
