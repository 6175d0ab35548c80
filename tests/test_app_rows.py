"""The Overview's panels draw their rows with ``Rows``, not Rich tables: the same lines, for less work."""

from __future__ import annotations

import pytest
from rich.columns import Columns
from rich.console import Console, Group
from rich.segment import Segment
from rich.text import Text

from geoloc_studio.app.widgets.rows import Rows, WordColumns

HEAD = [("project", Text("urban_canyon  (folder canyon/)", style="bold")),
        ("", Text("Synthetic city on British National Grid (Holborn / City of London): 1 m DSM with 6-80 m "
                  "buildings, narrow canyons, squares and parks", style="italic")),
        ("CRS", Text("EPSG:27700  (checking with PROJ ...)")), ("route", Text("data/[/old]/r.geojson")),
        ("elements", Text("tle/gps-ops_2022-02-04.txt, tle/galileo_2022-02-04.txt, tle/beidou_2022-02-04.txt"))]
PAIRS = [f"R{i:02d} {700 + 3 * i}" for i in range(1, 24)] + ["R24 1001"]


def _summary(slots) -> list:
    return [("route length", "3,103 m"), ("visual (GNSS-denied) length", "830 m  (26.7% of the route)"),
            ("GLONASS slots", Group(Text("24 of 25 in a slot by their orbit (ICD nominal slots, within 10°):"), slots,
                                    Text("R26 keeps its number"))),
            ("warning", "tle/galileo_2022-02-04.txt: 2 element set(s) are 3.0-3.1 days from the time window")]


SUMMARY = _summary(WordColumns(PAIRS, gap=2))
SETTINGS = [row for i in range(6) for row in ((f"setting_{i}_m", Text(f" {i * 1.5:g}")),
                                              ("", Text("comma-separated: gps, galileo, glonass, beidou, qzss",
                                                        style="dim")))]
CASES = {
    "inputs": Rows(HEAD, gap=1, label_style="dim"),
    "summary": Rows(SUMMARY, gap=2, label_style="dim", value_style="bold"),
    "settings": Rows(SETTINGS, gap=0, label_width=24, label_style="dim"),
}


def _lines(renderable, width: int) -> list[list[Segment]]:
    # As Textual's console draws (no highlighting of numbers, no emoji codes).
    console = Console(width=width, force_terminal=True, color_system="truecolor", highlight=False, emoji=False)
    lines = console.render_lines(renderable, console.options.update(width=width), pad=False)
    return [list(Segment.simplify(line)) for line in lines]


@pytest.mark.parametrize("name", CASES)
@pytest.mark.parametrize("width", [12, 20, 30, 44, 52, 60, 76, 100, 160])
def test_rows_draw_the_lines_of_the_rich_table_they_replace(name, width):
    rows = CASES[name]
    # Text and style, cell by cell; at widths where the table would narrow its labels too, it is the table.
    assert _lines(rows, width) == _lines(rows.table(), width)


@pytest.mark.parametrize("width", [6, 12, 17, 30, 44, 52, 60, 76, 100, 160])
def test_the_slot_pairs_lie_in_the_columns_rich_gave_them(width):
    # As the summary draws them (bold), and on their own as text.
    ours = Rows(_summary(WordColumns(PAIRS, gap=2)), gap=2, label_style="dim", value_style="bold")
    rich = Rows(_summary(Columns(PAIRS, padding=(0, 2))), gap=2, label_style="dim", value_style="bold").table()
    assert _lines(ours, width) == _lines(rich, width)
    plain = [["".join(s.text for s in line)] for line in _lines(WordColumns(PAIRS), width)]
    assert plain == [["".join(s.text for s in line)] for line in _lines(Columns(PAIRS, padding=(0, 2)), width)]


def test_rows_are_laid_out_once_per_width_though_textual_draws_them_twice():
    # Textual renders a panel's renderable for its height, then again for its lines, at one width:
    # the second render reuses the first's lines; another width lays them out again, correctly.
    class Counting(Console):
        values = 0

        def render_lines(self, *args, **kwargs):
            Counting.values += 1
            return super().render_lines(*args, **kwargs)

    rows = Rows(SETTINGS, gap=0, label_width=24, label_style="dim")
    console = Counting(width=60, force_terminal=True, color_system="truecolor", highlight=False, emoji=False)
    drawn = []
    for width in (60, 60, 44, 60):
        Counting.values = 0
        lines = console.render_lines(rows, console.options.update(width=width), pad=False)
        drawn.append((width, Counting.values - 1, [list(Segment.simplify(line)) for line in lines]))
    assert [n for _, n, _ in drawn] == [len(SETTINGS), 0, len(SETTINGS), len(SETTINGS)]
    for width, _, lines in drawn:
        assert lines == _lines(rows.table(), width)
