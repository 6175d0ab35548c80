"""Label/value rows laid out as a two-column ``rich.table.Table.grid``, without its cost.

The Overview's three panels (the project's inputs, the forecast summary, the settings as text)
were grids of Rich tables: drawing them was most of the 0.1 s between the project being read
and its full screen, since a table measures every cell, renders it, crops and pads it, and
Textual renders a panel twice (its height, then its lines). Here a label is padded to its
column and only the value is wrapped: the same lines as the table's (``tests/test_app_rows.py``
compares them), a fraction of the work (docs/app.md, "Start-up, session 7").
"""

from __future__ import annotations

from rich.cells import cell_len
from rich.columns import Columns
from rich.console import Console, ConsoleOptions, RenderableType, RenderResult
from rich.measure import Measurement
from rich.segment import Segment
from rich.style import Style
from rich.table import Table
from rich.text import Text


class Rows:
    """``rows`` of (label, value) drawn as ``Table.grid(padding=(0, gap))`` draws them, its label
    column styled ``label_style`` (``label_width`` cells wide, else as wide as its longest label)
    and its value column ``value_style``: a value wraps within its column, a row is as tall as its
    value. A value that is not text (the GLONASS slots' columns) is rendered into that width."""

    def __init__(self, rows: list[tuple[str | Text, RenderableType]], *, gap: int = 1, label_width: int | None = None,
                 label_style: str = "", value_style: str = "") -> None:
        # Text, not str: Rich reads a str cell as markup ("[/old]" in a path raised MarkupError).
        self.rows = [(_text(label), _text(value)) for label, value in rows]
        self.gap = gap
        self.label_width = label_width
        self.label_style = label_style
        self.value_style = value_style
        # Textual draws a Rich renderable twice per layout at the same width: for its height
        # (a whole render, line ends counted), then for its lines; the rows are laid out once.
        self._laid_out: tuple[tuple, list[Segment]] | None = None

    def table(self) -> Table:
        """The same rows as a Rich table (drawn so where the fast layout would differ from it)."""
        grid = Table.grid(padding=(0, self.gap))
        if self.label_width is None:
            grid.add_column(style=self.label_style)
        else:
            grid.add_column(width=self.label_width, style=self.label_style)
        grid.add_column(style=self.value_style)
        for label, value in self.rows:
            grid.add_row(label, value)
        return grid

    def _columns(self, console: Console, options: ConsoleOptions) -> tuple[int, int] | None:
        """The widths of the label column (with the gap) and the value column, as the table's
        would be; None where the table would also narrow the labels (a very narrow panel)."""
        if self.label_width is not None:
            label = self.label_width + self.gap
        else:
            label = max((lab.cell_len for lab, _ in self.rows), default=0) + self.gap
        value = max((Measurement.get(console, options, v).maximum for _, v in self.rows), default=0) or 1
        if label + value <= options.max_width:
            return label, value
        # Too wide: the table narrows the widest wrapable column down to the next one's width.
        value = options.max_width - label
        if value < 1 or (self.label_width is None and value < label):
            return None
        return label, value

    def __rich_measure__(self, console: Console, options: ConsoleOptions) -> Measurement:
        return Measurement.get(console, options, self.table())

    def __rich_console__(self, console: Console, options: ConsoleOptions) -> RenderResult:
        # What the lines depend on (the rows and styles are fixed for the object's life; a value's
        # height option is set below, so the caller's is not part of it).
        key = (id(console), options.max_width, options.min_width, options.legacy_windows, options.ascii_only)
        if self._laid_out is not None and self._laid_out[0] == key:
            yield from self._laid_out[1]
            return
        widths = self._columns(console, options)
        if widths is None:
            yield self.table()
            return
        segments = list(self._lines(console, options, *widths))
        self._laid_out = key, segments
        yield from segments

    def _lines(self, console: Console, options: ConsoleOptions, label_w: int, value_w: int) -> RenderResult:
        label_style = console.get_style(self.label_style) if self.label_style else Style()
        value_style = console.get_style(self.value_style) if self.value_style else Style()
        # A table cell's options: its column's width, left-justified (padded in the text's own
        # style), a word longer than the column cut with an ellipsis.
        value_options = options.update(width=value_w, justify="left", no_wrap=False, overflow="ellipsis",
                                       height=None, highlight=False)
        text_w = label_w - self.gap
        gap = Segment(" " * self.gap, label_style)
        blank_label = Segment(" " * label_w, label_style)
        new_line = Segment.line()
        for label, value in self.rows:
            lab = label.copy()
            lab.truncate(text_w, overflow="ellipsis", pad=True)
            first = [*Segment.apply_style(lab.render(console), label_style), gap]
            for i, line in enumerate(console.render_lines(value, value_options, style=value_style)):
                yield from first if i == 0 else (blank_label,)
                yield from line
                yield new_line


class WordColumns:
    """Plain ``words`` in as many columns as fit, row by row, as ``rich.columns.Columns(words,
    padding=(0, gap))`` lays them out (the GLONASS slots' ``R01 730`` pairs): without its table."""

    def __init__(self, words: list[str], *, gap: int = 2) -> None:
        self.words = list(words)
        self.gap = gap

    def columns(self) -> Columns:
        """The same words as Rich's columns (drawn so where a word is wider than the space)."""
        return Columns([Text(w) for w in self.words], padding=(0, self.gap))

    def __rich_console__(self, console: Console, options: ConsoleOptions) -> RenderResult:
        cells = [cell_len(w) for w in self.words]
        if not cells:
            return
        if max(cells) > options.max_width:
            yield self.columns()
            return
        # Rich's search: the most columns whose widest words, with the gaps, fit.
        count = len(cells)
        while count > 1:
            widths = [max(cells[c::count]) for c in range(count)]
            if sum(widths) + self.gap * (count - 1) <= options.max_width:
                break
            count -= 1
        widths = [max(cells[c::count]) for c in range(count)]
        gap = " " * self.gap
        new_line = Segment.line()
        for start in range(0, len(self.words), count):
            row = self.words[start:start + count]
            row += [""] * (count - len(row))
            yield Segment(gap.join(w + " " * (widths[c] - cell_len(w)) for c, w in enumerate(row)))
            yield new_line


def _text(value: RenderableType) -> RenderableType:
    return Text(value) if isinstance(value, str) else value
