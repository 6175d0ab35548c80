"""Run/cancel the forecast, its progress and elapsed time, then the summary."""

from __future__ import annotations

from rich.console import Group
from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, Label, ProgressBar, Static

from geoloc_studio.app.widgets import css_beside
from geoloc_studio.app.widgets.rows import Rows, WordColumns


class ForecastPanel(Vertical):
    DEFAULT_CSS = css_beside(__file__)

    def __init__(self, *, id: str | None = None):
        super().__init__(id=id)
        self.run_button = Button("Run forecast (f)", id="run-forecast", variant="primary")
        self.cancel_button = Button("Cancel (esc)", id="cancel-forecast", variant="error", disabled=True)
        self.bar = ProgressBar(total=1.0, show_eta=False, id="forecast-progress")
        self.status_line = Label("", id="forecast-status")
        self.summary_box = Static("", id="forecast-summary")

    def compose(self) -> ComposeResult:
        with Horizontal(classes="buttons"):
            yield self.run_button
            yield self.cancel_button
        yield self.bar
        yield self.status_line
        yield self.summary_box

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        if event.button is self.run_button:
            self.app.run_action("run_forecast")
        elif event.button is self.cancel_button:
            self.app.run_action("cancel_forecast")

    def running(self, on: bool) -> None:
        self.run_button.disabled = on
        self.cancel_button.disabled = not on
        if on:
            self.bar.update(progress=0.0)

    def progress(self, fraction: float, text: str) -> None:
        self.bar.update(progress=max(0.0, min(fraction, 1.0)))
        self.status(text)

    def status(self, text: str, style: str = "") -> None:
        self.status_line.update(Text(text, style=style))

    def summary(self, rows: list[tuple] | None) -> None:
        if not rows:
            self.summary_box.update(Text("no forecast yet", style="dim"))
            return
        self.summary_box.update(Rows([(k, _value(v)) for k, v in rows], gap=2, label_style="dim", value_style="bold"))


def _value(value):
    """A summary value as text; the GLONASS slots (``forecast.start_screen.SlotSummary``, or its
    JSON form in a kept start screen) as its sentence over columns of ``R01 730`` pairs: wrapped
    as words, a pair broke across two lines."""
    if isinstance(value, dict):  # (the kept screen's form: drawn before that module is imported)
        head, pairs, notes = value["head"], value["pairs"], value["notes"]
    elif (pairs := getattr(value, "pairs", None)) is not None:
        head, notes = value.head, value.notes
    else:
        return str(value)
    return Group(Text(head.rstrip(": ") + ":"), WordColumns(pairs, gap=2), *(Text(note) for note in notes))
