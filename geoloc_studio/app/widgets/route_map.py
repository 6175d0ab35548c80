"""The route over the shaded DSM, north up, coloured by localisation mode."""

from __future__ import annotations

from typing import TYPE_CHECKING

from textual import events

from geoloc_studio.app.messages import CursorMoved
from geoloc_studio.app.widgets import css_beside
from geoloc_studio.app.widgets.canvas_widget import CanvasWidget

if TYPE_CHECKING:
    from geoloc_studio.app.canvas import CellCanvas
    from geoloc_studio.app.drawing import MapView, Raster, RouteLayer, TrackLayer


class RouteMap(CanvasWidget):
    """Zoom with :meth:`zoom` (or the mouse wheel), pan with :meth:`pan` (or by dragging with the
    left button); a click that did not drag moves the cursor."""

    DEFAULT_CSS = css_beside(__file__)

    def __init__(self, *, id: str | None = None, classes: str | None = None):
        super().__init__(id=id, classes=classes)
        self.raster: Raster | None = None
        self.route: RouteLayer | None = None
        self.track: TrackLayer | None = None
        self._view: MapView | None = None
        self.message = "loading the route and the DSM..."
        self._fitted = False
        self._drag: tuple[int, int, float, float] | None = None  # pointer cell and view centre at the press
        self._dragged = False

    def set_layers(self, raster: Raster | None, route: RouteLayer | None) -> None:
        self.raster = raster
        self.route = route
        self.redraw()

    def set_track(self, track: TrackLayer | None) -> None:
        """A drive's GNSS track drawn over the route (None: none)."""
        self.track = track
        self.redraw()

    def set_cursor(self, index: int) -> None:
        if self.route is not None:
            self.route.cursor = index
            self._keep_cursor_visible()
            self.redraw()

    def fit(self) -> None:
        self._fitted = False
        self.redraw()

    @property
    def view(self) -> MapView:
        # Made on first use: drawing.py needs numpy, which loads after the first frame.
        if self._view is None:
            from geoloc_studio.app.drawing import MapView

            self._view = MapView()
        return self._view

    def zoom(self, factor: float) -> None:
        """Zoom by ``factor`` (> 1 zooms in) about the map centre."""
        import numpy as np
        self.view.m_per_dot = float(np.clip(self.view.m_per_dot / factor, 0.05, 500.0))
        self.redraw()

    def pan(self, cells_x: float, cells_y: float) -> None:
        """Move the view by a number of cells (x east, y north)."""
        self.view.centre_x_m += cells_x * 2 * self.view.m_per_dot
        self.view.centre_y_m += cells_y * 4 * self.view.m_per_dot
        self.redraw()

    def centre_on_cursor(self) -> None:
        if self.route is not None and len(self.route.x_m):
            i = self.route.cursor
            self.view.centre_x_m = float(self.route.x_m[i])
            self.view.centre_y_m = float(self.route.y_m[i])
            self.redraw()

    def _keep_cursor_visible(self) -> None:
        if self.route is None or not self._fitted:
            return
        w, h = self.size.width, self.size.height
        dx, dy = self.view.to_dots(self.route.x_m[self.route.cursor], self.route.y_m[self.route.cursor], w, h)
        if not (4 <= dx < 2 * w - 4 and 4 <= dy < 4 * h - 4):
            self.centre_on_cursor()

    def draw(self, canvas: CellCanvas) -> None:
        from geoloc_studio.app.drawing import draw_map
        if self.route is None:
            canvas.text(canvas.height // 2, 2, self.message, self.palette.muted)
            return
        if not self._fitted:
            if self.raster is not None and len(self.route.x_m) == 0:
                box = self.raster.bounds
            else:
                box = (self.route.x_m.min(), self.route.y_m.min(), self.route.x_m.max(), self.route.y_m.max())
            self.view.fit(*box, canvas.width, canvas.height)
            self._fitted = True
        draw_map(canvas, self.view, self.raster, self.route, self.track, self.palette)

    def on_mouse_scroll_up(self, event: events.MouseScrollUp) -> None:
        event.stop()
        self.zoom(1.25)

    def on_mouse_scroll_down(self, event: events.MouseScrollDown) -> None:
        event.stop()
        self.zoom(0.8)

    def on_mouse_down(self, event: events.MouseDown) -> None:
        if event.button != 1:
            return
        self._drag = (event.screen_x, event.screen_y, self.view.centre_x_m, self.view.centre_y_m)
        self._dragged = False
        self.capture_mouse()

    def on_mouse_move(self, event: events.MouseMove) -> None:
        if self._drag is None:
            return
        x0, y0, cx_m, cy_m = self._drag
        dx, dy = event.screen_x - x0, event.screen_y - y0
        if not (dx or dy) and not self._dragged:
            return
        self._dragged = True
        # The ground under the pointer follows it: a cell is 2 dots wide and 4 tall, y runs down.
        self.view.centre_x_m = cx_m - dx * 2 * self.view.m_per_dot
        self.view.centre_y_m = cy_m + dy * 4 * self.view.m_per_dot
        self.redraw()

    def on_mouse_up(self, event: events.MouseUp) -> None:
        if self._drag is not None:
            self._drag = None
            self.release_mouse()

    def on_click(self, event: events.Click) -> None:
        import numpy as np
        if self._dragged:  # the end of a drag, not a click
            self._dragged = False
            return
        if self.route is None or not len(self.route.x_m):
            return
        w, h = self.size.width, self.size.height
        x_m = self.view.centre_x_m + ((event.x + 0.5) * 2 - w) * self.view.m_per_dot
        y_m = self.view.centre_y_m - ((event.y + 0.5) * 4 - 2 * h) * self.view.m_per_dot
        i = int(np.argmin(np.hypot(self.route.x_m - x_m, self.route.y_m - y_m)))
        self.post_message(CursorMoved(i))
