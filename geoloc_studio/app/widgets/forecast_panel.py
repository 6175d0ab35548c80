"""Run/cancel the forecast, its progress and elapsed time, then the summary."""

from __future__ import annotations

from rich.table import Table
from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, Label, ProgressBar, Static

from geoloc_studio.app.widgets import css_beside


class ForecastPanel(Vertical):
    DEFAULT_CSS = css_beside(__file__)

    def compose(self) -> ComposeResult:
        with Horizontal(classes="buttons"):
            yield Button("Run forecast (f)", id="run-forecast", variant="primary")
            yield Button("Cancel (esc)", id="cancel-forecast", variant="error", disabled=True)
        yield ProgressBar(total=1.0, show_eta=False, id="forecast-progress")
        yield Label("", id="forecast-status")
        yield Static("", id="forecast-summary")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        if event.button.id == "run-forecast":
            self.app.run_action("run_forecast")
        elif event.button.id == "cancel-forecast":
            self.app.run_action("cancel_forecast")

    def running(self, on: bool) -> None:
        self.query_one("#run-forecast", Button).disabled = on
        self.query_one("#cancel-forecast", Button).disabled = not on
        if on:
            self.query_one("#forecast-progress", ProgressBar).update(progress=0.0)

    def progress(self, fraction: float, text: str) -> None:
        self.query_one("#forecast-progress", ProgressBar).update(progress=max(0.0, min(fraction, 1.0)))
        self.status(text)

    def status(self, text: str, style: str = "") -> None:
        self.query_one("#forecast-status", Label).update(Text(text, style=style))

    def summary(self, rows: list[tuple[str, str]] | None) -> None:
        if not rows:
            self.query_one("#forecast-summary", Static).update(Text("no forecast yet", style="dim"))
            return
        grid = Table.grid(padding=(0, 2))
        grid.add_column(style="dim")
        grid.add_column(style="bold")
        for k, v in rows:
            grid.add_row(k, v)
        self.query_one("#forecast-summary", Static).update(grid)
