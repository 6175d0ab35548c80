"""The first screen: what ``project.toml`` says, painted before the studio's heavy modules load.

Importing numpy, pydantic, the forecast package and every pane, then mounting the Overview,
took the terminal a second or more to show anything. This screen needs only Textual and the
standard library (``tomllib``): it shows the project's name, inputs and time window at once
and says what is loading; the main screen replaces it when the project is read.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from rich.table import Table
from rich.text import Text
from textual.app import ComposeResult
from textual.screen import Screen
from textual.widgets import Footer, Header, Static

PROJECT_FILE = "project.toml"


@dataclass(frozen=True)
class ProjectPeek:
    """What the first screen shows of a project, read without validating it (that comes next)."""

    name: str
    folder: str
    description: str
    crs: str
    route: str
    dsm: str
    dtm: str
    elements: str
    drives: str  # the drives' names, as the Overview lists them
    window: str


def peek_project(path: Path) -> ProjectPeek | None:
    """The project file at ``path`` (a folder or its ``project.toml``) in a few words; None when it
    cannot be read: the real load reports why."""
    file = path / PROJECT_FILE if path.is_dir() else path
    try:
        data = tomllib.loads(file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None

    def table(key: str) -> dict:
        value = data.get(key)
        return value if isinstance(value, dict) else {}

    def words(value) -> str:
        if isinstance(value, datetime):
            return value.strftime("%Y-%m-%d %H:%M")
        if isinstance(value, list):
            return ", ".join(str(v) for v in value)
        return "" if value is None else str(value)

    inputs, forecast = table("inputs"), table("forecast")
    route = inputs.get("route")
    drives = inputs.get("drives")
    start, end = forecast.get("start_utc"), forecast.get("end_utc")
    return ProjectPeek(
        name=words(data.get("name")) or file.parent.name,
        folder=file.parent.name,
        description=words(data.get("description")),
        crs=words(data.get("crs")),
        route=words(route.get("path") if isinstance(route, dict) else route),
        dsm=words(inputs.get("dsm")),
        dtm=words(inputs.get("dtm")),
        elements=words(inputs.get("elements")),
        drives=", ".join(words(d.get("name")) for d in drives if isinstance(d, dict)) if isinstance(drives, list) else "",
        window=f"{words(start)} .. {words(end)} UTC" if start and end else "",
    )


class StartScreen(Screen):
    """The project's name and inputs, and what is loading, until the main screen is ready."""

    CSS_PATH = "start.tcss"

    def __init__(self, path: Path, peek: ProjectPeek | None) -> None:
        super().__init__()
        self.path, self.peek = path, peek

    def compose(self) -> ComposeResult:
        yield Header()
        yield Static(self._body(), id="start-body")
        yield Footer()

    def _body(self):
        p = self.peek
        if p is None:
            return Text(f"opening {self.path} ...", style="bold")
        grid = Table.grid(padding=(0, 1))
        grid.add_column(style="dim")
        grid.add_column()
        grid.add_row("project", Text(f"{p.name}  (folder {p.folder}/)", style="bold"))
        if p.description:
            grid.add_row("", Text(p.description, style="italic"))
        for label, value in (("CRS", p.crs), ("route", p.route), ("DSM", p.dsm), ("DTM", p.dtm),
                             ("elements", p.elements), ("window", p.window)):
            if value:
                grid.add_row(label, value)
        grid.add_row("drives", p.drives or "none")
        grid.add_row("", "")
        grid.add_row("", Text("loading the project, its cached forecast and the map ...", style="dim"))
        return grid
