"""Base for widgets that paint a :class:`CellCanvas` (drawn once per size/content change)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from textual.strip import Strip
from textual.widget import Widget

from geoloc_studio.app.palette import DARK, Palette, palette_for

if TYPE_CHECKING:
    from geoloc_studio.app.canvas import CellCanvas


class CanvasWidget(Widget):
    """Subclasses implement :meth:`draw`; call :meth:`redraw` when their data changes.

    Focusable so that a tab's picture holds the focus and the app's keys reach the app.
    """

    can_focus = True

    def __init__(self, *, id: str | None = None, classes: str | None = None):
        super().__init__(id=id, classes=classes)
        self._strips: list[Strip] = []
        self._drawn_size: tuple[int, int] | None = None

    def on_mount(self) -> None:
        self.app.theme_changed_signal.subscribe(self, lambda _theme: self.redraw())

    @property
    def palette(self) -> Palette:
        """The colours of the app's theme (the dark palette outside an app)."""
        try:
            app = self.app
        except Exception:  # noqa: BLE001 - no active app (a widget drawn on its own)
            return DARK
        return palette_for(app.current_theme.dark, app.theme_variables)

    def draw(self, canvas: CellCanvas) -> None:
        raise NotImplementedError

    def redraw(self) -> None:
        self._drawn_size = None
        self.refresh()

    def render_canvas(self) -> list[Strip]:
        """Draw now if stale; returns the strips (one per row)."""
        from geoloc_studio.app.canvas import CellCanvas
        w, h = self.size.width, self.size.height
        if self._drawn_size != (w, h):
            if w <= 0 or h <= 0:
                self._strips = []
            else:
                canvas = CellCanvas(w, h, self.palette.background)
                self.draw(canvas)
                self._strips = [Strip(segments, w) for segments in canvas.lines()]
            self._drawn_size = (w, h)
        return self._strips

    def render_line(self, y: int) -> Strip:
        strips = self.render_canvas()
        if 0 <= y < len(strips):
            return strips[y]
        return Strip.blank(self.size.width)
