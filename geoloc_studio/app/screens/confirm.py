"""Unsaved changes before quitting (or opening another project): save first, discard them, or stay."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, Label


class QuitScreen(ModalScreen[str]):
    """Dismisses with ``"save"``, ``"discard"`` or ``"cancel"``."""

    CSS_PATH = "confirm.tcss"
    BINDINGS = [
        Binding("escape", "choose('cancel')", "Stay"),
        Binding("s", "choose('save')", "Save and quit"),
        Binding("d", "choose('discard')", "Quit without saving"),
    ]

    def __init__(self, summary: str, verb: str = "quit"):
        """``verb``: what the buttons do after saving or discarding ("quit", "open", "create")."""
        super().__init__()
        self._summary = summary
        self._verb = verb

    def compose(self) -> ComposeResult:
        with Vertical(id="quit-box"):
            yield Label("There are unsaved changes", id="quit-title")
            yield Label(self._summary, id="quit-summary")
            with Horizontal(id="quit-buttons"):
                yield Button(f"Save and {self._verb} (s)", id="save", variant="primary")
                discard = "Quit without saving" if self._verb == "quit" else f"Discard and {self._verb}"
                yield Button(f"{discard} (d)", id="discard", variant="error")
                yield Button("Stay (esc)", id="cancel")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id or "cancel")

    def action_choose(self, choice: str) -> None:
        self.dismiss(choice)
