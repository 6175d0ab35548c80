"""Everything the app reports (errors in full), newest last: each entry with its time, wrapped to
the panel's width (again after a resize), filtered by a search."""

from __future__ import annotations

import re
from datetime import datetime

from rich.table import Table
from rich.text import Text
from textual import events
from textual.widgets import RichLog

from geoloc_studio.app.widgets import css_beside

_STYLE = {"info": "", "warning": "yellow", "error": "bold red", "done": "green", "detail": "grey62"}
_MATCH = "reverse"


class LogPanel(RichLog):
    DEFAULT_CSS = css_beside(__file__)

    def __init__(self, *, id: str | None = None):
        # min_width: RichLog renders at least 78 columns wide by default, cut off at 80x24.
        super().__init__(id=id, wrap=True, markup=False, highlight=False, min_width=20)
        self.entries: list[tuple[str, str]] = []  # (level, text)
        self.times: list[datetime] = []  # when each entry came, local time
        self.query = ""  # shown: only the entries that contain it (any case); "" shows all
        self._width = 0
        # Hidden (another tab shows), the panel has no width: RichLog would wrap at min_width, so
        # what comes then is written when the panel shows again.
        self._shown = False
        self._behind = False

    def add(self, level: str, text: str, when: datetime | None = None) -> None:
        self.entries.append((level, text))
        self.times.append(when or datetime.now())
        if not self.is_mounted or not self._matches(len(self.entries) - 1):
            return
        if self._shown:
            self.write(self._row(len(self.entries) - 1))
        else:
            self._behind = True

    def on_mount(self) -> None:
        # The Log tab mounts when first shown: what was reported before is written now.
        for i in self.matching():
            self.write(self._row(i))

    def matching(self) -> list[int]:
        """Indices of the entries the search shows."""
        return [i for i in range(len(self.entries)) if self._matches(i)]

    def search(self, query: str) -> int:
        """Show only the entries containing ``query`` (any case), matches highlighted; returns their count."""
        self.query = query
        self.rewrite()
        return len(self.matching())

    def rewrite(self) -> None:
        """Render the shown entries again at the current width."""
        self.clear()
        for i in self.matching():
            self.write(self._row(i))

    def _matches(self, i: int) -> bool:
        return not self.query or self.query.casefold() in self.entries[i][1].casefold()

    def _row(self, i: int) -> Table:
        level, text = self.entries[i]
        body = Text(text, style=_STYLE.get(level, ""))
        if self.query:
            body.highlight_regex(re.compile(re.escape(self.query), re.IGNORECASE), _MATCH)
        # A grid keeps the time and level in their own column: a wrapped line starts under the text.
        grid = Table.grid(padding=(0, 1), expand=True)
        grid.add_column(width=8, style="grey50", no_wrap=True)
        grid.add_column(width=7, no_wrap=True)
        grid.add_column(ratio=1, overflow="fold")
        grid.add_row(self.times[i].strftime("%H:%M:%S"), Text(level, style=_STYLE.get(level, "")), body)
        return grid

    def on_show(self) -> None:
        self._shown = True
        if self._behind:
            self._behind = False
            self.rewrite()

    def on_hide(self) -> None:
        self._shown = False

    def on_resize(self, event: events.Resize) -> None:
        # The first size is RichLog's business (it writes what came before it); later ones re-wrap.
        if self._size_known and event.size.width != self._width:
            self.rewrite()
        self._width = event.size.width
