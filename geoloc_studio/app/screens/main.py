"""The studio's one working screen: a tab per pane (``app/panes``), the status line and the footer."""

from __future__ import annotations

from typing import TypeVar

from textual import events, on
from textual.app import ComposeResult
from textual.screen import Screen
from textual.widgets import Footer, Header, Static, TabbedContent, TabPane, Tabs

from geoloc_studio.app.panes import PANES
from geoloc_studio.app.panes.base import Pane

P = TypeVar("P", bound=Pane)

TAB_PADDING = 2  # a Tab's padding (Textual's ``padding: 0 1``)


def tab_labels(panes: list[type[Pane]] | list[Pane], width: int, active: str) -> list[str]:
    """The tabs' labels in the first style whose row fits in ``width`` columns.

    ``Route [2]``, else ``2 Route``, else only the shown tab named (``1 2 3 Sky 4 ...``): a tab
    bar wider than the terminal scrolls, and the tabs off its edge (at 80 columns the Overview
    and the Time tab) could be neither read nor clicked.
    """
    styles = [
        [f"{p.LABEL} [{p.KEY}]" for p in panes],
        [f"{p.KEY} {p.LABEL}" for p in panes],
        [f"{p.KEY} {p.LABEL}" if active == p.TAB else p.KEY for p in panes],
    ]
    return next((labels for labels in styles if sum(len(t) + TAB_PADDING for t in labels) <= width), styles[-1])


class MainScreen(Screen):
    CSS_PATH = "main.tcss"

    def __init__(self) -> None:
        super().__init__()
        self.panes: list[Pane] = [cls() for cls in PANES]
        self.panes[0]._built = True  # the first tab's widgets are mounted with the screen; the others when shown
        self.tabs = TabbedContent(id="tabs", initial=PANES[0].TAB)
        self.status = Static("", id="status")

    def pane(self, cls: type[P]) -> P:
        """The pane of class ``cls``."""
        return next(p for p in self.panes if isinstance(p, cls))

    def pane_for_tab(self, tab: str) -> Pane | None:
        return next((p for p in self.panes if tab == p.TAB), None)

    def active_pane(self) -> Pane | None:
        return self.pane_for_tab(self.tabs.active)

    async def build_hidden_panes(self) -> None:
        """Mount the hidden tabs' widgets, one tab per frame, after the first screen is up."""
        for pane in self.panes:
            if not pane._built:
                await pane.build()
                self.call_after_refresh(self.build_hidden_panes)
                return

    def watch_focused(self, focused) -> None:
        # Keys belong to the focused widget's pane: with nothing focused (a field was left, a
        # blank spot clicked) the tab's keys would be dead, so its key widget takes the focus back.
        if focused is None:
            self.call_after_refresh(self._refocus)

    def _refocus(self) -> None:
        pane = self.active_pane()
        target = pane.focus_target() if pane is not None else None
        if self.focused is None and target is not None and self.is_attached:
            target.focus()

    def on_mount(self) -> None:
        # Left/right belong to the route cursor; tabs switch with their digit or a click.
        self.tabs.query_one(Tabs).can_focus = False

    def on_resize(self, event: events.Resize) -> None:
        self._label_tabs(event.size.width)

    @on(TabbedContent.TabActivated)
    def _tab_shown(self, event: TabbedContent.TabActivated) -> None:
        self._label_tabs(self.size.width)

    def _label_tabs(self, width: int) -> None:
        labels = tab_labels(self.panes, width, self.tabs.active)
        for pane, label in zip(self.panes, labels, strict=True):
            tab = self.tabs.get_tab(pane.TAB)
            if tab.label_text != label:
                tab.label = label

    def compose(self) -> ComposeResult:
        yield Header()
        with self.tabs:
            for pane in self.panes:
                with TabPane(f"{pane.LABEL} [{pane.KEY}]", id=pane.TAB):
                    yield pane
        yield self.status
        yield Footer()
