"""Every key of the app, grouped, generated from the action table."""

from __future__ import annotations

from rich.table import Table
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Static

INTRO = (
    "geoloc-studio shows where GNSS will fail along a route (red: visual localisation needed, "
    "green: GNSS is enough, grey: not forecast or the DSM cannot tell) and lets you edit those "
    "segments. Move the cursor along the route; the sky view shows what the antenna sees there: "
    "the horizon mask (brown) and the satellite tracks over the time window, solid when usable, "
    "dotted when blocked. Every action is also in the command palette (ctrl+p)."
)


def help_table() -> Table:
    from geoloc_studio.app.panes import all_actions

    table = Table(show_header=True, header_style="bold", box=None, padding=(0, 2), expand=True)
    table.add_column("keys", style="bold cyan", no_wrap=True)
    table.add_column("action")
    group = None
    for _, a in all_actions():
        if a.group != group:
            group = a.group
            table.add_row(Text(group, style="bold yellow"), "")
        table.add_row(Text(a.shown_keys), Text(a.title))  # Text: a str cell is read as markup
    table.add_row(Text("Anywhere", style="bold yellow"), "")
    table.add_row("ctrl+p", "Command palette (every action by name)")
    table.add_row("tab / shift+tab", "Move the focus between widgets")
    table.add_row("mouse", "Click the map or the strip to move the cursor; click the time bar to scrub; wheel zooms the map")
    return table


class HelpScreen(ModalScreen[None]):
    CSS_PATH = "help.tcss"
    BINDINGS = [Binding("escape,q,question_mark,f1", "dismiss", "Close help")]

    def compose(self) -> ComposeResult:
        with VerticalScroll(id="help-body"):
            yield Static(Text("geoloc-studio: keys", style="bold"), id="help-title")
            yield Static(INTRO, id="help-intro")
            yield Static(help_table())
            yield Static(Text("escape closes this help", style="dim"))

    def action_dismiss(self) -> None:
        self.dismiss(None)
