"""The segments as a table; highlighting a row selects that segment for editing."""

from __future__ import annotations

from rich.text import Text
from textual.binding import Binding
from textual.widgets import DataTable

from geoloc_studio.app.messages import SegmentChosen
from geoloc_studio.app.widgets import css_beside

COLUMNS = ("id", "start m", "end m", "length m", "mode", "source", "availability", "note")


class SegmentsTable(DataTable):
    DEFAULT_CSS = css_beside(__file__)
    # Left/right move the route cursor (as everywhere else), not a cell cursor.
    BINDINGS = [
        Binding("left", "app.step(-1)", "cursor -5 m", show=False),
        Binding("right", "app.step(1)", "cursor +5 m", show=False),
        Binding("enter", "app.goto_selected", "go to segment", show=False),
    ]

    def __init__(self, *, id: str | None = None):
        super().__init__(id=id, cursor_type="row", zebra_stripes=True)
        self._ids: list[str] = []
        self._quiet = False

    def on_mount(self) -> None:
        self.add_columns(*COLUMNS)

    def show(self, rows: list[tuple], selected_id: str | None) -> None:
        """Replace the rows: tuples of (id, start_m, end_m, mode, source, availability, note)."""
        self._quiet = True
        try:
            self.clear()
            self._ids = []
            for seg_id, start_m, end_m, mode, source, availability, note in rows:
                mode_txt = Text(mode, style="bold red" if mode == "visual" else "bold green")
                avail = "-" if availability is None else f"{availability:.0%}"
                self.add_row(
                    seg_id, f"{start_m:.1f}", f"{end_m:.1f}", f"{end_m - start_m:.1f}",
                    mode_txt, source, avail, note, key=seg_id,
                )
                self._ids.append(seg_id)
            self.select(selected_id)
        finally:
            self._quiet = False

    def select(self, segment_id: str | None) -> None:
        if segment_id in self._ids:
            row = self._ids.index(segment_id)
            if self.cursor_row != row:
                self._quiet = True
                try:
                    self.move_cursor(row=row)
                finally:
                    self._quiet = False

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        event.stop()
        if not self._quiet and event.row_key is not None and event.row_key.value is not None:
            self.post_message(SegmentChosen(str(event.row_key.value)))
