"""The Overview's panels draw their rows with ``Rows``, not Rich tables: the same lines, for less work."""

from __future__ import annotations

import pytest
from rich.columns import Columns
from rich.console import Console, Group
from rich.segment import Segment
from rich.text import Text

from geoloc_studio.app.widgets.rows import Rows

HEAD = [("project", Text("urban_canyon  (folder canyon/)", style="bold")),
        ("", Text("Synthetic city on British National Grid (Holborn / City of London): 1 m DSM with 6-80 m "
                  "buildings, narrow canyons, squares and parks", style="italic")),
        ("CRS", Text("EPSG:27700  (checking with PROJ ...)")), ("route", Text("data/[/old]/r.geojson")),
        ("elements", Text("tle/gps-ops_2022-02-04.txt, tle/galileo_2022-02-04.txt, tle/beidou_2022-02-04.txt"))]
SLOTS = Group(Text("24 of 25 in a slot by their orbit (ICD nominal slots, within 10°):"),
              Columns([f"R{i:02d} {700 + 3 * i}" for i in range(1, 25)], padding=(0, 2)), Text("R26 keeps its number"))
SUMMARY = [("route length", "3,103 m"), ("visual (GNSS-denied) length", "830 m  (26.7% of the route)"),
           ("GLONASS slots", SLOTS),
           ("warning", "tle/galileo_2022-02-04.txt: 2 element set(s) are 3.0-3.1 days from the time window")]
SETTINGS = [row for i in range(6) for row in ((f"setting_{i}_m", Text(f" {i * 1.5:g}")),
                                              ("", Text("comma-separated: gps, galileo, glonass, beidou, qzss",
                                                        style="dim")))]
CASES = {
    "inputs": Rows(HEAD, gap=1, label_style="dim"),
    "summary": Rows(SUMMARY, gap=2, label_style="dim", value_style="bold"),
    "settings": Rows(SETTINGS, gap=0, label_width=24, label_style="dim"),
}


def _lines(renderable, width: int) -> list[list[Segment]]:
    console = Console(width=width, force_terminal=True, color_system="truecolor")
    lines = console.render_lines(renderable, console.options.update(width=width), pad=False)
    return [list(Segment.simplify(line)) for line in lines]


@pytest.mark.parametrize("name", CASES)
@pytest.mark.parametrize("width", [12, 20, 30, 44, 52, 60, 76, 100, 160])
def test_rows_draw_the_lines_of_the_rich_table_they_replace(name, width):
    rows = CASES[name]
    # Text and style, cell by cell; at widths where the table would narrow its labels too, it is the table.
    assert _lines(rows, width) == _lines(rows.table(), width)
