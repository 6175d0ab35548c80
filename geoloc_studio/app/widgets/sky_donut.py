"""The sky donut of the cursor sample: horizon mask, satellite tracks, the satellites now."""

from __future__ import annotations

from typing import TYPE_CHECKING

from geoloc_studio.app.widgets import css_beside
from geoloc_studio.app.widgets.canvas_widget import CanvasWidget

if TYPE_CHECKING:
    from geoloc_studio.app.canvas import CellCanvas
    from geoloc_studio.app.drawing import DonutData


class SkyDonut(CanvasWidget):
    DEFAULT_CSS = css_beside(__file__)

    def __init__(self, *, id: str | None = None, classes: str | None = None):
        super().__init__(id=id, classes=classes)
        self.data: DonutData | None = None
        self.message = "no forecast yet: press f to run it"

    def set_data(self, data: DonutData | None) -> None:
        self.data = data
        self.redraw()

    def draw(self, canvas: CellCanvas) -> None:
        from geoloc_studio.app.drawing import draw_donut
        if self.data is None:
            canvas.text(canvas.height // 2, 2, self.message, self.palette.muted)
            return
        draw_donut(canvas, self.data, self.palette)
