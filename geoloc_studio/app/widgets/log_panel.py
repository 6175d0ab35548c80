"""Everything the app reports (errors in full), newest last."""

from __future__ import annotations

from rich.text import Text
from textual.widgets import RichLog

from geoloc_studio.app.widgets import css_beside

_STYLE = {"info": "", "warning": "yellow", "error": "bold red"}


class LogPanel(RichLog):
    DEFAULT_CSS = css_beside(__file__)

    def __init__(self, *, id: str | None = None):
        super().__init__(id=id, wrap=True, markup=False, highlight=False)
        self.entries: list[tuple[str, str]] = []

    def add(self, level: str, text: str) -> None:
        self.entries.append((level, text))
        self.write(Text(f"{level:<7} {text}", style=_STYLE.get(level, "")))
