"""The project's inputs and what the checks (same as `geoloc-studio check`) found."""

from __future__ import annotations

from rich.console import Group
from rich.table import Table
from rich.text import Text
from textual.widgets import Static

from geoloc_studio.app.widgets import css_beside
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

    def show_error(self, error: str) -> None:
        self.update(Text(f"✖ {printable(error)}", style="bold red"))

    def show(self, project, findings: list | None, error: str | None = None) -> None:
        m = project.model
        # Until PROJ has checked it (see Project.load's crs_later), the CRS is shown as not yet known good.
        crs = m.crs if project.crs_checked else f"{m.crs}  (checking with PROJ ...)"
        head = _head(m.name, project.root.name, m.description,
                     [("CRS", crs),
                      ("route", m.inputs.route.path + (f" [{m.inputs.route.layer}]" if m.inputs.route.layer else "")),
                      ("DSM", ", ".join(m.inputs.dsm)), ("DTM", m.inputs.dtm or ""),
                      ("elements", ", ".join(m.inputs.elements)),
                      ("drives", ", ".join(d.name for d in m.inputs.drives) or "none")])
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


def _head(name: str, folder: str, description: str, rows: list[tuple[str, str]]) -> Table:
    """The project's name and inputs (the rows with a value)."""
    head = Table.grid(padding=(0, 1))
    head.add_column(style="dim")
    head.add_column()
    # Text, not str: Rich reads a str cell as markup, so a path such as "data/[/old]/r.geojson"
    # raised MarkupError and a route layer "[streets]" vanished; printable: the first frame shows
    # the file before the model has validated it
    head.add_row("project", Text(printable(f"{name}  (folder {folder}/)"), style="bold"))
    if description:
        head.add_row("", Text(printable(description), style="italic"))
    for label, value in rows:
        if value:
            head.add_row(label, Text(printable(value)))
    return head
