"""The Log tab: everything the app reported, errors in full."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.widget import Widget

from geoloc_studio.app.panes.base import Pane
from geoloc_studio.app.widgets.log_panel import LogPanel


class LogPane(Pane):
    TAB, KEY, LABEL, TITLE = "log", "7", "Log", "Log"
    LAZY = False  # written to from the start

    def __init__(self) -> None:
        super().__init__(id="log-pane")
        self.log_panel = LogPanel(id="log-panel")

    def compose(self) -> ComposeResult:
        yield self.log_panel

    def focus_target(self) -> Widget:
        return self.log_panel

    def add(self, level: str, text: str, detail: str = "") -> None:
        self.log_panel.add(level, text)
        if detail:
            self.log_panel.add("detail", detail)
