"""A chart over the forecast window (the Time tab): one sample's satellites or one segment's fix share."""

from __future__ import annotations

from typing import TYPE_CHECKING

from textual import events

from geoloc_studio.app.messages import EpochChosen
from geoloc_studio.app.widgets import css_beside
from geoloc_studio.app.widgets.canvas_widget import CanvasWidget

if TYPE_CHECKING:
    from geoloc_studio.app.canvas import CellCanvas
    from geoloc_studio.app.time_drawing import SampleChart, SegmentChart


class TimeChart(CanvasWidget):
    """Shows a :class:`SampleChart` or a :class:`SegmentChart`; a click moves the time marker there."""

    DEFAULT_CSS = css_beside(__file__)

    def __init__(self, *, id: str | None = None, classes: str | None = None):
        super().__init__(id=id, classes=classes)
        self.chart: SampleChart | SegmentChart | None = None
        self.message = "no forecast yet: press f to run it"

    def set_chart(self, chart: SampleChart | SegmentChart | None, message: str = "") -> None:
        self.chart = chart
        if message:
            self.message = message
        self.redraw()

    def draw(self, canvas: CellCanvas) -> None:
        from geoloc_studio.app.time_drawing import SampleChart, draw_sample_chart, draw_segment_chart
        p = self.palette
        if self.chart is None:
            canvas.text(canvas.height // 2, 2, self.message, p.muted)
        elif isinstance(self.chart, SampleChart):
            draw_sample_chart(canvas, self.chart, p)
        else:
            draw_segment_chart(canvas, self.chart, p)

    def on_click(self, event: events.Click) -> None:
        from geoloc_studio.app.time_drawing import epoch_at
        if self.chart is not None and self.chart.series.times_utc.size:
            self.post_message(EpochChosen(epoch_at(event.x, self.size.width, self.chart.series.times_utc.size)))
