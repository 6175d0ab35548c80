"""A legend line whose colours are the picture's: rewritten when the theme changes."""

from __future__ import annotations

from collections.abc import Callable

from textual.widgets import Static

from geoloc_studio.app.palette import Palette, palette_for


class Legend(Static):
    """``Legend(text_of)``: ``text_of(palette)`` is the legend's markup in that palette's colours."""

    def __init__(self, text_of: Callable[[Palette], str], *, id: str | None = None, classes: str = "legend"):
        super().__init__("", id=id, classes=classes)
        self.text_of = text_of

    def on_mount(self) -> None:
        self._show()
        self.app.theme_changed_signal.subscribe(self, lambda _theme: self._show())

    def _show(self) -> None:
        self.update(self.text_of(palette_for(self.app.current_theme.dark, self.app.theme_variables)))
