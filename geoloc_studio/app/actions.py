"""Every key of the app in one table: the bindings, the help screen and the command palette use it."""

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


ACTIONS: list[Action] = [
    # project
    Action("ctrl+s", "save", "Save project", "Project", True, short="Save"),
    Action("ctrl+o", "open_project", "Open another project", "Project"),
    Action("ctrl+n", "new_project", "New project from a route, DSM and element sets", "Project"),
    Action("q,ctrl+q", "quit", "Quit (asks when there are unsaved changes)", "Project", True, "q / ctrl+q", "Quit"),
    Action("question_mark,f1", "help", "Help: every key", "Project", True, "? / F1", "Help"),
    # views
    Action("1", "show_tab('overview')", "Show Overview (inputs, settings, forecast)", "Views"),
    Action("2", "show_tab('route')", "Show Route map", "Views"),
    Action("3", "show_tab('sky')", "Show Sky view", "Views"),
    Action("4", "show_tab('segments')", "Show Segments table", "Views"),
    Action("5", "show_tab('drives')", "Show Drives", "Views"),
    Action("6", "show_tab('jobs')", "Show Jobs (map builds)", "Views"),
    Action("7", "show_tab('log')", "Show Log", "Views"),
    # forecast
    Action("f", "run_forecast", "Run forecast", "Forecast", True, short="Forecast"),
    Action("escape", "cancel_forecast", "Cancel the running forecast", "Forecast"),
    # cursor
    Action("right", "step(1)", "Cursor forward one sample", "Route cursor", False, "→"),
    Action("left", "step(-1)", "Cursor back one sample", "Route cursor", False, "←"),
    Action("shift+right", "step(20)", "Cursor forward 20 samples", "Route cursor", False, "shift+→"),
    Action("shift+left", "step(-20)", "Cursor back 20 samples", "Route cursor", False, "shift+←"),
    Action("home", "step_to('start')", "Cursor to the route start", "Route cursor"),
    Action("end", "step_to('end')", "Cursor to the route end", "Route cursor"),
    Action("n", "jump_segment(1)", "Cursor to the next segment", "Route cursor", True, short="Next seg"),
    Action("p", "jump_segment(-1)", "Cursor to the previous segment", "Route cursor"),
    # map
    Action("plus,equals_sign", "zoom(2.0)", "Zoom in", "Map", False, "+ / ="),
    Action("minus", "zoom(0.5)", "Zoom out", "Map", False, "-"),
    Action("0", "fit_map", "Fit the whole route", "Map"),
    Action("c", "centre_map", "Centre the map on the cursor", "Map"),
    Action("h,ctrl+left", "pan(-8,0)", "Pan west", "Map", False, "h / ctrl+←"),
    Action("l,ctrl+right", "pan(8,0)", "Pan east", "Map", False, "l / ctrl+→"),
    Action("k,ctrl+up", "pan(0,4)", "Pan north", "Map", False, "k / ctrl+↑"),
    Action("j,ctrl+down", "pan(0,-4)", "Pan south", "Map", False, "j / ctrl+↓"),
    # sky
    Action("full_stop", "epoch(1)", "Time forward one epoch", "Sky", False, "."),
    Action("comma", "epoch(-1)", "Time back one epoch", "Sky", False, ","),
    Action("greater_than_sign", "epoch(12)", "Time forward 12 epochs", "Sky", False, ">"),
    Action("less_than_sign", "epoch(-12)", "Time back 12 epochs", "Sky", False, "<"),
    Action("G", "toggle_constellation('gps')", "Show/hide GPS", "Sky"),
    Action("E", "toggle_constellation('galileo')", "Show/hide Galileo", "Sky"),
    Action("R", "toggle_constellation('glonass')", "Show/hide GLONASS", "Sky"),
    Action("C", "toggle_constellation('beidou')", "Show/hide BeiDou", "Sky"),
    Action("J", "toggle_constellation('qzss')", "Show/hide QZSS", "Sky"),
    Action("w", "toggle_window", "Tracks: whole time window / one hour either side", "Sky"),
    Action("v", "export_sky", "Export the sky plot (SVG + PNG)", "Sky"),
    # segments
    Action("a", "add_segment", "Add a segment at the cursor", "Segments", True, short="Add seg"),
    Action("x", "split_segment", "Split the segment at the cursor", "Segments"),
    Action("m", "merge_segment", "Merge the selected segment with the next", "Segments"),
    Action("left_square_bracket", "move_end('start')", "Move the selected segment's start to the cursor", "Segments", False, "["),
    Action("right_square_bracket", "move_end('end')", "Move the selected segment's end to the cursor", "Segments", False, "]"),
    Action("delete,backspace", "delete_segment", "Delete the selected segment", "Segments", False, "delete / backspace"),
    Action("t", "toggle_mode", "Toggle the selected segment's mode (visual / gnss)", "Segments"),
    Action("e", "edit_note", "Edit the selected segment's note", "Segments"),
    # drives and map builds
    Action("d", "toggle_track", "Show/hide the selected drive's GNSS track on the Route map", "Drives"),
    Action("b", "build_map", "Build a visual map of the selected segment from a drive", "Drives", True, short="Build map"),
    Action("ctrl+x", "cancel_job", "Cancel the selected map build", "Drives"),
    Action("ctrl+z", "undo", "Undo", "Edit", True, short="Undo"),
    Action("ctrl+y", "redo", "Redo", "Edit", True, short="Redo"),
]


# Keys that act even while a text field has focus (the rest are left to the field).
_PRIORITY = {"ctrl+s", "ctrl+q", "ctrl+o", "ctrl+n"}


def bindings() -> list[Binding]:
    out = []
    for a in ACTIONS:
        for n, key in enumerate(a.keys.split(",")):
            out.append(Binding(key, a.action, a.short or a.title, show=a.footer and n == 0, priority=key in _PRIORITY))
    return out
