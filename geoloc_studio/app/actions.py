"""Keys as data: the bindings, the help screen and the command palette are all made from ``Action`` rows."""

from __future__ import annotations

from dataclasses import dataclass

from textual.binding import Binding


@dataclass(frozen=True)
class Action:
    keys: str  # textual key names, comma-separated
    action: str  # action string (method ``action_<name>`` on the app, with arguments)
    title: str  # shown in the footer, the help screen and the command palette
    group: str
    footer: bool = False
    key_label: str = ""  # how the help screen prints the keys, when the key names read badly
    short: str = ""  # footer label

    @property
    def shown_keys(self) -> str:
        return self.key_label or self.keys.replace(",", " / ")


# The app's own keys; each pane declares its keys in its module (``ACTIONS``) and owns them.
APP_ACTIONS: list[Action] = [
    # project
    Action("ctrl+s", "save", "Save project", "Project", True, short="Save"),
    Action("ctrl+o", "open_project", "Open another project", "Project"),
    Action("ctrl+r", "reload_project", "Reload project.toml from disk (drops unsaved edits)", "Project"),
    Action("ctrl+n", "new_project", "New project from a route, DSM and element sets", "Project"),
    Action("q,ctrl+q", "quit", "Quit (asks when there are unsaved changes)", "Project", True, "q / ctrl+q", "Quit"),
    Action("question_mark,f1", "help", "Help: every key", "Project", True, "? / F1", "Help"),
    # forecast (project-wide: the Overview pane runs it)
    Action("f", "run_forecast", "Run forecast", "Forecast", True, short="Forecast"),
    Action("escape", "cancel_forecast", "Cancel the running forecast", "Forecast"),
    Action("ctrl+z", "undo", "Undo", "Edit", True, short="Undo"),
    Action("ctrl+y", "redo", "Redo", "Edit", True, short="Redo"),
]
# The help screen's order of the groups.
GROUPS = ("Project", "Views", "Forecast", "Route cursor", "Map", "Sky", "Time", "Segments", "Drives", "Jobs", "QA", "Log", "Edit")


# Keys that act even while a text field has focus (the rest are left to the field).
_PRIORITY = {"ctrl+s", "ctrl+q", "ctrl+o", "ctrl+n"}


def bindings(actions: list[Action]) -> list[Binding]:
    out = []
    for a in actions:
        for n, key in enumerate(a.keys.split(",")):
            out.append(Binding(key, a.action, a.short or a.title, show=a.footer and n == 0, priority=key in _PRIORITY))
    return out
