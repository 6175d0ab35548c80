"""The Log tab: everything the app reported, errors in full, each with its time; ``/`` filters it."""

from __future__ import annotations

from datetime import datetime

from rich.markup import escape
from textual import on
from textual.app import ComposeResult
from textual.widget import Widget
from textual.widgets import Input, Static

from geoloc_studio.app.actions import Action
from geoloc_studio.app.panes.base import Pane
from geoloc_studio.app.widgets.log_panel import LogPanel


class LogPane(Pane):
    ACTIONS = [
        Action("slash", "search_log", "Search the log (shows only the matching entries)", "Log", True, "/", "Search"),
        Action("escape", "clear_search", "Clear the log search (else: cancel the running forecast)", "Log"),
    ]

    def __init__(self) -> None:
        super().__init__(id="log-pane")
        self.log_panel = LogPanel(id="log-panel")
        self.search_line = Static("", id="log-search-line", classes="legend")
        self.search_input = Input(placeholder="search the log: shows the entries containing this (any case)",
                                  id="log-search")

    def compose(self) -> ComposeResult:
        yield self.log_panel
        yield self.search_line
        yield self.search_input

    def on_mount(self) -> None:
        self.search_input.display = False
        self.search_line.display = False

    def focus_target(self) -> Widget:
        return self.log_panel

    def add(self, level: str, text: str, detail: str = "", when: datetime | None = None) -> None:
        self.log_panel.add(level, text, when)
        if detail:
            self.log_panel.add("detail", detail, when)
        if self.log_panel.query:
            self._show_count()

    def action_search_log(self) -> None:
        self.search_input.display = True
        self.search_input.focus()

    def action_clear_search(self) -> None:
        if not self.log_panel.query and not self.search_input.display:
            self.studio.action_cancel_forecast()
            return
        self.search_input.value = ""
        self.search_input.display = False
        self.log_panel.search("")
        self.search_line.display = False
        self.log_panel.focus()

    @on(Input.Changed, "#log-search")
    def _typed(self, event: Input.Changed) -> None:
        event.stop()
        self.log_panel.search(event.value)
        self._show_count()

    @on(Input.Submitted, "#log-search")
    def _submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self.log_panel.focus()

    def _show_count(self) -> None:
        q = self.log_panel.query
        self.search_line.display = bool(q)
        n, total = len(self.log_panel.matching()), len(self.log_panel.entries)
        self.search_line.update(f"{n} of {total} entries contain [bold]{escape(q)}[/]   [dim]/ edits the search, "
                                "escape shows every entry[/]")
