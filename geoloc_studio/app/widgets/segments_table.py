"""The segments as a table; highlighting a row selects that segment for editing."""

from __future__ import annotations

from rich.text import Text

from geoloc_studio.app.messages import SegmentChosen
from geoloc_studio.app.widgets import css_beside
from geoloc_studio.app.widgets.keyed_table import KeyedTable

COLUMNS = ("id", "start m", "end m", "length m", "mode", "source", "worst availability", "note")


class SegmentsTable(KeyedTable):
    """Up/down pick a segment, Enter (or a click) also moves the cursor to it.

    Selection is pushed by the app with :meth:`show`/:meth:`select`; only the user's own moves
    post :class:`SegmentChosen` (the table's highlight events also fire for programmatic moves).
    """

    DEFAULT_CSS = css_beside(__file__)

    def on_mount(self) -> None:
        self.add_columns(*COLUMNS)

    def show(self, rows: list[tuple], selected_id: str | None) -> None:
        """Replace the rows: tuples of (id, start_m, end_m, mode, source, availability, note)."""
        self.start_rows()
        for seg_id, start_m, end_m, mode, source, availability, note in rows:
            mode_txt = Text(mode, style="bold red" if mode == "visual" else "bold green")
            avail = "-" if availability is None else f"{availability:.0%}"
            self.add_keyed_row(
                seg_id, seg_id, f"{start_m:.1f}", f"{end_m:.1f}", f"{end_m - start_m:.1f}",
                mode_txt, source, avail, note,
            )
        self.select(selected_id)

    def chosen(self, key: str, by_enter: bool) -> SegmentChosen:
        return SegmentChosen(key, by_enter)
