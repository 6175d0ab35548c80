"""The route cursor's keys, shared by the panes that show the route (Route, Sky, Segments)."""

from __future__ import annotations

from geoloc_studio.app.actions import Action
from geoloc_studio.app.messages import CursorMoved
from geoloc_studio.app.panes.base import Pane
from geoloc_studio.app.session import Change


def epoch_actions(noun: str, group: str) -> list[Action]:
    """The keys that move the forecast epoch (shared by the Sky and Time tabs, which show it)."""
    return [
        Action("full_stop", "epoch(1)", f"{noun} forward one epoch", group, False, "."),
        Action("comma", "epoch(-1)", f"{noun} back one epoch", group, False, ","),
        Action("greater_than_sign", "epoch(12)", f"{noun} forward 12 epochs", group, False, ">"),
        Action("less_than_sign", "epoch(-12)", f"{noun} back 12 epochs", group, False, "<"),
    ]


class CursorPane(Pane):
    """A pane whose arrow keys move the route cursor."""

    ACTIONS = [
        Action("right", "step(1)", "Cursor forward one sample", "Route cursor", False, "→"),
        Action("left", "step(-1)", "Cursor back one sample", "Route cursor", False, "←"),
        Action("shift+right", "step(20)", "Cursor forward 20 samples", "Route cursor", False, "shift+→"),
        Action("shift+left", "step(-20)", "Cursor back 20 samples", "Route cursor", False, "shift+←"),
        Action("home", "step_to('start')", "Cursor to the route start", "Route cursor"),
        Action("end", "step_to('end')", "Cursor to the route end", "Route cursor"),
        Action("n", "jump_segment(1)", "Cursor to the next segment", "Route cursor", True, short="Next seg"),
        Action("p", "jump_segment(-1)", "Cursor to the previous segment", "Route cursor"),
        Action("g", "go_to", "Go to a chainage (1250, 1.25km) or a segment id (seg-002)", "Route cursor"),
        Action("slash", "search_notes", "Search the segment notes (the next match after the cursor)", "Route cursor",
               False, "/"),
    ]

    def action_step(self, n: int) -> None:
        if self.session.n_samples:
            self.post_message(CursorMoved(self.session.cursor + n))

    def action_step_to(self, where: str) -> None:
        if self.session.n_samples:
            self.post_message(CursorMoved(0 if where == "start" else self.session.n_samples - 1))

    def action_go_to(self) -> None:
        from geoloc_studio.app.screens.prompt import PromptScreen

        def done(text: str | None) -> None:
            if text and text.strip():
                self._went(lambda: self.session.go_to(text))

        self.app.push_screen(PromptScreen("Go to: a chainage (1250, 1250 m, 1.25km) or a segment id (seg-002)",
                                          placeholder="1250"), done)

    def action_search_notes(self) -> None:
        from geoloc_studio.app.screens.prompt import PromptScreen

        def done(text: str | None) -> None:
            if text and text.strip():
                self._went(lambda: self.session.search_notes(text))

        # The last query is offered again: Enter goes on to its next match.
        self.app.push_screen(PromptScreen("Search the segment notes (the next match after the cursor)",
                                          self.session.last_search, placeholder="e.g. tunnel"), done)

    def _went(self, go) -> None:
        from geoloc_studio.errors import GeolocError

        try:
            changes, where = go()
        except GeolocError as exc:
            self.notify(str(exc), severity="warning", timeout=6)
            return
        self.notify(f"at {where}", timeout=4)
        if changes:
            self.changed(changes | Change.SELECTION)

    def action_jump_segment(self, direction: int) -> None:
        s = self.session
        target, wrapped = s.neighbour_segment(direction) if s.samples is not None else (None, False)
        if target is None:
            self.notify("no segments", timeout=3)
            return
        if wrapped:
            where = "no segment ahead: back to the first" if direction > 0 else "no segment behind: on to the last"
            self.notify(f"{where}, {target.id}", timeout=3)
        self.changed(s.goto_segment(target) | Change.SELECTION)
