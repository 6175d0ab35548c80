"""The route cursor's keys, shared by the panes that show the route (Route, Sky, Segments)."""

from __future__ import annotations

from geoloc_studio.app.actions import Action
from geoloc_studio.app.messages import CursorMoved
from geoloc_studio.app.panes.base import Pane
from geoloc_studio.app.session import Change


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
    ]

    def action_step(self, n: int) -> None:
        if self.session.n_samples:
            self.post_message(CursorMoved(self.session.cursor + n))

    def action_step_to(self, where: str) -> None:
        if self.session.n_samples:
            self.post_message(CursorMoved(0 if where == "start" else self.session.n_samples - 1))

    def action_jump_segment(self, direction: int) -> None:
        s = self.session
        target = s.neighbour_segment(direction) if s.samples is not None else None
        if target is None:
            self.notify("no segments", timeout=3)
            return
        self.changed(s.goto_segment(target) | Change.SELECTION)
