"""The project's inputs and what the checks (same as `geoloc-studio check`) found."""

from __future__ import annotations

from rich.console import Group
from rich.table import Table
from rich.text import Text
from textual.widgets import Static

from geoloc_studio.app.widgets import css_beside
from geoloc_studio.app.widgets.rows import Rows
from geoloc_studio.errors import printable

_MARK = {"ok": ("✔", "green"), "warning": ("▲", "yellow"), "error": ("✖", "bold red")}


class InputsPanel(Static):
    DEFAULT_CSS = css_beside(__file__)

    def __init__(self, *, id: str | None = None):
        super().__init__("checking inputs...", id=id)

    def show_peek(self, peek, path) -> None:
        """What ``project.toml`` says (``app.peek.ProjectPeek``, None: unreadable) while the project loads."""
        if peek is None:
            self.update(Text(f"opening {path} ...", style="bold"))
            return
        head = _head(peek.name, peek.folder, peek.description,
                     [("CRS", peek.crs), ("route", peek.route), ("DSM", peek.dsm), ("DTM", peek.dtm),
                      ("elements", peek.elements), ("window", peek.window), ("drives", peek.drives or "none")])
        self.update(Group(head, Text(""), Text("loading the project, its cached forecast and the map ...", style="dim")))

    def show_glance(self, head: list) -> None:
        """What :meth:`show` shows of the project at a fresh start (``forecast.start_screen.head_of``,
        kept for this start) while it loads: the CRS marked as not yet checked."""
        name, folder, description, rows = head
        self.update(Group(_head(name, folder, description, _crs_checking(rows)), Text(""),
                          Text("checking inputs...", style="dim")))

    def show_error(self, error: str) -> None:
        self.update(Text(f"✖ {printable(error)}", style="bold red"))

    def show(self, project, findings: list | None, error: str | None = None) -> None:
        from geoloc_studio.forecast.start_screen import head_of

        name, folder, description, rows = head_of(project)
        # Until PROJ has checked it (see Project.load's crs_later), the CRS is shown as not yet known good.
        head = _head(name, folder, description, _crs_checking(rows) if not project.crs_checked else rows)
        parts = [head, Text("")]
        if error:
            parts.append(Text(f"✖ the checks failed: {error}", style="bold red"))
        elif findings is None:
            parts.append(Text("checking inputs...", style="dim"))
        else:
            n_err = sum(f.level == "error" for f in findings)
            n_warn = sum(f.level == "warning" for f in findings)
            summary = "all inputs ok" if not (n_err or n_warn) else f"{n_err} error(s), {n_warn} warning(s)"
            parts.append(Text(f"Checks: {summary}", style="bold red" if n_err else ("bold yellow" if n_warn else "bold green")))
            grid = Table.grid(padding=(0, 1))
            grid.add_column(width=1)
            grid.add_column(style="cyan", width=9)
            grid.add_column(ratio=1)
            # Paths inside the project read better relative to it.
            root = f"{project.root}/"
            for f in findings:
                mark, style = _MARK.get(f.level, ("?", ""))
                body = Text(f.message.replace(root, ""))
                if f.fix and f.level != "ok":
                    body.append(f"\n→ {f.fix}", style="dim")
                grid.add_row(Text(mark, style=style), f.topic, body)
            parts.append(grid)
        self.update(Group(*parts))


def _crs_checking(rows: list[tuple[str, str]]) -> list[tuple[str, str]]:
    return [(label, f"{value}  (checking with PROJ ...)" if label == "CRS" else value) for label, value in rows]


def _head(name: str, folder: str, description: str, rows: list[tuple[str, str]]) -> Rows:
    """The project's name and inputs (the rows with a value)."""
    # Text, not str: Rich reads a str cell as markup, so a path such as "data/[/old]/r.geojson"
    # raised MarkupError and a route layer "[streets]" vanished; printable: the first frame shows
    # the file before the model has validated it
    head = [("project", Text(printable(f"{name}  (folder {folder}/)"), style="bold"))]
    if description:
        head.append(("", Text(printable(description), style="italic")))
    head += [(label, Text(printable(value))) for label, value in rows if value]
    return Rows(head, gap=1, label_style="dim")
