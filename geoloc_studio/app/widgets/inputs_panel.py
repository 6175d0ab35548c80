"""The project's inputs and what the checks (same as `geoloc-studio check`) found."""

from __future__ import annotations

from rich.console import Group
from rich.table import Table
from rich.text import Text
from textual.widgets import Static

from geoloc_studio.app.widgets import css_beside

_MARK = {"ok": ("✔", "green"), "warning": ("▲", "yellow"), "error": ("✖", "bold red")}


class InputsPanel(Static):
    DEFAULT_CSS = css_beside(__file__)

    def __init__(self, *, id: str | None = None):
        super().__init__("checking inputs...", id=id)

    def show(self, project, findings: list | None, error: str | None = None) -> None:
        m = project.model
        head = Table.grid(padding=(0, 1))
        head.add_column(style="dim")
        head.add_column()
        head.add_row("project", Text(f"{m.name}  (folder {project.root.name}/)", style="bold"))
        if m.description:
            head.add_row("", Text(m.description, style="italic"))
        head.add_row("CRS", m.crs)
        head.add_row("route", m.inputs.route.path + (f" [{m.inputs.route.layer}]" if m.inputs.route.layer else ""))
        head.add_row("DSM", ", ".join(m.inputs.dsm))
        if m.inputs.dtm:
            head.add_row("DTM", m.inputs.dtm)
        head.add_row("elements", ", ".join(m.inputs.elements))
        head.add_row("drives", ", ".join(d.name for d in m.inputs.drives) or "none")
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
