"""A row-cursor table whose rows stand for keys (segment ids, drive names, job ids)."""

from __future__ import annotations

from typing import Any

from textual.message import Message
from textual.widgets import DataTable


class KeyedTable(DataTable):
    """Only the user's own moves say which key is chosen.

    The table's highlight events also fire when the app moves the cursor to mirror a
    selection made elsewhere, so subclasses post their message from the key actions and the
    Enter/click event instead. ``chosen(key, by_enter)`` builds that message.
    """

    def __init__(self, *, id: str | None = None):
        super().__init__(id=id, cursor_type="row", zebra_stripes=True)
        self.row_keys: list[Any] = []

    # The row cursor has no use for these: they go on to the pane (the route cursor's keys).
    PASSED_ON = frozenset({"cursor_left", "cursor_right", "scroll_home", "scroll_end"})

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        return action not in self.PASSED_ON and super().check_action(action, parameters)

    def chosen(self, key: Any, by_enter: bool) -> Message:
        raise NotImplementedError

    def start_rows(self) -> None:
        self.clear()
        self.row_keys = []

    def add_keyed_row(self, key: Any, *cells) -> None:
        self.add_row(*cells, key=str(key))
        self.row_keys.append(key)

    def select(self, key: Any) -> None:
        if key in self.row_keys:
            row = self.row_keys.index(key)
            if self.cursor_row != row:
                self.move_cursor(row=row, animate=False)

    def _post_chosen(self, by_enter: bool) -> None:
        if 0 <= self.cursor_row < len(self.row_keys):
            self.post_message(self.chosen(self.row_keys[self.cursor_row], by_enter))

    def action_cursor_up(self) -> None:
        super().action_cursor_up()
        self._post_chosen(False)

    def action_cursor_down(self) -> None:
        super().action_cursor_down()
        self._post_chosen(False)

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        event.stop()
        self._post_chosen(True)
