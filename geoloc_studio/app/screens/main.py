"""The studio's one working screen: a tab per pane (``app/panes``), the status line and the footer."""

from __future__ import annotations

from typing import TypeVar

from textual.app import ComposeResult
from textual.screen import Screen
from textual.widgets import Footer, Header, Static, TabbedContent, TabPane, Tabs

from geoloc_studio.app.panes import PANES
from geoloc_studio.app.panes.base import Pane

P = TypeVar("P", bound=Pane)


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

    def compose(self) -> ComposeResult:
        yield Header()
        with self.tabs:
            for pane in self.panes:
                with TabPane(f"{pane.LABEL} [{pane.KEY}]", id=pane.TAB):
                    yield pane
        yield self.status
        yield Footer()
