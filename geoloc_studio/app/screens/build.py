"""Pick the drive to build a segment's visual map from: Enter builds, escape cancels."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Label, OptionList
from textual.widgets.option_list import Option


class BuildScreen(ModalScreen[str | None]):
    """``choices``: (drive name, description); dismisses with the drive's name or None."""

    CSS_PATH = "build.tcss"
    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, title: str, choices: list[tuple[str, str]], default: str | None):
        super().__init__()
        self._title, self._choices, self._default = title, choices, default

    def compose(self) -> ComposeResult:
        with Vertical(id="build-box"):
            yield Label(self._title, id="build-title")
            yield OptionList(*(Option(text, id=name) for name, text in self._choices), id="build-drives")
            yield Label("↑ ↓ pick the drive, Enter queues the build, escape cancels", id="build-hint")

    def on_mount(self) -> None:
        options = self.query_one(OptionList)
        names = [n for n, _ in self._choices]
        options.highlighted = names.index(self._default) if self._default in names else 0
        options.focus()

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        self.dismiss(event.option.id)

    def action_cancel(self) -> None:
        self.dismiss(None)
