"""`geoloc-studio new` inside the app: a project folder from a route, DSM tiles and element sets."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, Input, Label

from geoloc_studio.app.screens.open_project import PathSuggester

FIELDS = (
    ("folder", "project folder to create", "my_project"),
    ("route", "route file (GeoJSON, GPX, KML, GeoPackage, Shapefile, CSV)", "route.geojson"),
    ("dsm", "DSM GeoTIFF tile(s), comma-separated", "dsm.tif"),
    ("tle", "TLE/3LE/OMM file(s), comma-separated", "tle/gps-ops.txt, tle/galileo.txt"),
)


class NewProjectScreen(ModalScreen[dict | None]):
    """Dismisses with ``{"folder", "route", "dsm": [...], "tle": [...]}`` or None."""

    CSS_PATH = "new_project.tcss"
    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def compose(self) -> ComposeResult:
        with Vertical(id="new-box"):
            yield Label("New project (same as `geoloc-studio new`)", id="new-title")
            for name, label, placeholder in FIELDS:
                yield Label(label, classes="new-label")
                # Completion (→) of folders for the project, of files for the inputs.
                yield Input(placeholder=placeholder, id=f"new-{name}", suggester=PathSuggester(files=name != "folder"))
            yield Label("", id="new-error")
            with Horizontal(id="new-buttons"):
                yield Button("Create and open", id="create", variant="primary")
                yield Button("Cancel (esc)", id="cancel")

    def _values(self) -> dict | None:
        vals = {name: self.query_one(f"#new-{name}", Input).value.strip() for name, _, _ in FIELDS}
        missing = [name for name, v in vals.items() if not v]
        if missing:
            self.query_one("#new-error", Label).update(f"please fill in: {', '.join(missing)}")
            return None
        vals["dsm"] = [p.strip() for p in vals["dsm"].split(",") if p.strip()]
        vals["tle"] = [p.strip() for p in vals["tle"].split(",") if p.strip()]
        return vals

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "cancel":
            self.dismiss(None)
        elif (vals := self._values()) is not None:
            self.dismiss(vals)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        if (vals := self._values()) is not None:
            self.dismiss(vals)

    def action_cancel(self) -> None:
        self.dismiss(None)
