"""The time window as a bar: one column per slice of epochs, green where the sample has a fix."""

from __future__ import annotations

from typing import TYPE_CHECKING

from textual import events

from geoloc_studio.app.messages import EpochChosen
from geoloc_studio.app.widgets import css_beside
from geoloc_studio.app.widgets.canvas_widget import CanvasWidget

if TYPE_CHECKING:
    import numpy as np

    from geoloc_studio.app.canvas import CellCanvas


class TimeScrubber(CanvasWidget):
    """Row 0: the marker; row 1: the bar (green = a fix at every epoch of the column, else red); row 2: times."""

    DEFAULT_CSS = css_beside(__file__)

    def __init__(self, *, id: str | None = None, classes: str | None = None):
        super().__init__(id=id, classes=classes)
        self.times_utc: np.ndarray | None = None
        self.fix: np.ndarray | None = None  # (e,) bool: a fix at the cursor sample
        self.epoch = 0

    def set_data(self, times_utc: np.ndarray | None, fix: np.ndarray | None, epoch: int) -> None:
        self.times_utc, self.fix, self.epoch = times_utc, fix, epoch
        self.redraw()

    def _column_of(self, epoch: int, width: int) -> int:
        n = len(self.times_utc)
        return int(round(epoch / max(n - 1, 1) * (width - 1)))

    def draw(self, canvas: CellCanvas) -> None:
        import numpy as np
        p = self.palette
        canvas.fill[:] = p.background
        if self.times_utc is None or self.fix is None or len(self.times_utc) == 0:
            canvas.text(0, 1, "no forecast yet", p.muted)
            return
        w = canvas.width
        n = len(self.times_utc)
        edges = np.linspace(0, n, w + 1).astype(np.int64)
        for c in range(w):
            a, b = edges[c], max(edges[c + 1], edges[c] + 1)
            ok = self.fix[a:min(b, n)].all() if a < n else self.fix[-1]
            canvas.fill[2:4, c] = p.gnss_shade_sel if ok else p.visual_shade_sel
        col = self._column_of(self.epoch, w)
        canvas.text(0, col, "▼", p.cursor)
        canvas.text(1, col, "┃", p.cursor, None)
        if canvas.height > 2:
            for frac in (0.0, 0.25, 0.5, 0.75, 1.0):
                i = int(round(frac * (n - 1)))
                label = str(self.times_utc[i].astype("datetime64[m]")).replace("T", " ")[5:]
                c = int(round(frac * (w - 1)))
                c = min(max(c - len(label) // 2, 0), w - len(label))
                canvas.text(2, c, label, p.text)

    def on_click(self, event: events.Click) -> None:
        import numpy as np
        if self.times_utc is None or len(self.times_utc) == 0:
            return
        n = len(self.times_utc)
        frac = event.x / max(self.size.width - 1, 1)
        self.post_message(EpochChosen(int(round(np.clip(frac, 0, 1) * (n - 1)))))
