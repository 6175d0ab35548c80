"""Usable satellites along the route (worst epoch and mean), the minimum line and the segments."""

from __future__ import annotations

from typing import TYPE_CHECKING

from textual import events

from geoloc_studio.app.messages import CursorMoved
from geoloc_studio.app.widgets import css_beside
from geoloc_studio.app.widgets.canvas_widget import CanvasWidget

if TYPE_CHECKING:
    from geoloc_studio.app.canvas import CellCanvas
    from geoloc_studio.app.drawing import StripData


class ChainageStrip(CanvasWidget):
    DEFAULT_CSS = css_beside(__file__)

    def __init__(self, *, id: str | None = None, classes: str | None = None):
        super().__init__(id=id, classes=classes)
        self.data: StripData | None = None
        self.message = "no forecast yet: press f to run it"

    def set_data(self, data: StripData | None) -> None:
        self.data = data
        self.redraw()

    def set_cursor(self, chainage_m: float) -> None:
        if self.data is not None:
            self.data.cursor_m = chainage_m
            self.redraw()

    def draw(self, canvas: CellCanvas) -> None:
        from geoloc_studio.app.drawing import draw_strip
        if self.data is None:
            canvas.text(canvas.height // 2, 2, self.message, self.palette.muted)
            return
        draw_strip(canvas, self.data, self.palette)

    def on_click(self, event: events.Click) -> None:
        import numpy as np

        from geoloc_studio.app.drawing import STRIP_LABEL_COLS
        if self.data is None or not self.data.chainage_m.size:
            return
        plot_w = max(self.size.width - STRIP_LABEL_COLS, 2)
        frac = (event.x - STRIP_LABEL_COLS + 0.5) / plot_w
        c = float(np.clip(frac, 0, 1)) * float(self.data.chainage_m[-1])
        self.post_message(CursorMoved(int(np.argmin(np.abs(self.data.chainage_m - c)))))
