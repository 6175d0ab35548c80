"""The segments as a table; highlighting a row selects that segment for editing."""

from __future__ import annotations

from rich.text import Text
from textual.binding import Binding
from textual.widgets import DataTable

from geoloc_studio.app.messages import SegmentChosen
from geoloc_studio.app.widgets import css_beside

COLUMNS = ("id", "start m", "end m", "length m", "mode", "source", "worst availability", "note")


class SegmentsTable(DataTable):
    """Up/down pick a segment, Enter (or a click) also moves the cursor to it.

    Selection is pushed by the app with :meth:`show`/:meth:`select`; only the user's own moves
    post :class:`SegmentChosen` (the table's highlight events also fire for programmatic moves).
    """

    DEFAULT_CSS = css_beside(__file__)
    # Left/right move the route cursor (as everywhere else), not a cell cursor.
    BINDINGS = [
        Binding("left", "app.step(-1)", "cursor back", show=False),
        Binding("right", "app.step(1)", "cursor forward", show=False),
        Binding("home", "app.step_to('start')", "cursor to start", show=False),
        Binding("end", "app.step_to('end')", "cursor to end", show=False),
    ]

    def __init__(self, *, id: str | None = None):
        super().__init__(id=id, cursor_type="row", zebra_stripes=True)
        self._ids: list[str] = []

    def on_mount(self) -> None:
        self.add_columns(*COLUMNS)

    def show(self, rows: list[tuple], selected_id: str | None) -> None:
        """Replace the rows: tuples of (id, start_m, end_m, mode, source, availability, note)."""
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

    def select(self, segment_id: str | None) -> None:
        if segment_id in self._ids:
            row = self._ids.index(segment_id)
            if self.cursor_row != row:
                self.move_cursor(row=row, animate=False)

    def _chosen(self, goto: bool) -> None:
        if 0 <= self.cursor_row < len(self._ids):
            self.post_message(SegmentChosen(self._ids[self.cursor_row], goto))

    def action_cursor_up(self) -> None:
        super().action_cursor_up()
        self._chosen(False)

    def action_cursor_down(self) -> None:
        super().action_cursor_down()
        self._chosen(False)

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        event.stop()
        self._chosen(True)
