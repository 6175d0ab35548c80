"""The Segments tab: the segments table, their edits (undoable), and asking for a map build."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.widget import Widget
from textual.widgets import Static

from geoloc_studio.app.actions import Action
from geoloc_studio.app.messages import BuildRequested
from geoloc_studio.app.panes.cursor import CursorPane
from geoloc_studio.app.panes.route import strip_legend
from geoloc_studio.app.panes.viewer_key import VIEW_ACTION, ViewerKey
from geoloc_studio.app.session import Change
from geoloc_studio.app.widgets.chainage_strip import ChainageStrip
from geoloc_studio.app.widgets.legend import Legend
from geoloc_studio.app.widgets.segments_table import SegmentsTable
from geoloc_studio.app.workers import reported

KEYS_HELP = ("[dim]a add  x split  m merge with next  [ ] move start/end to cursor  "
             "del delete  t toggle mode  e note  b build map  ctrl+z/ctrl+y undo/redo  enter go to[/]")


def _edits():
    """The edit commands, imported on first use (they pull in the forecast package)."""
    from geoloc_studio.app import edits

    return edits


class SegmentsPane(ViewerKey, CursorPane):
    ACTIONS = [
        Action("a", "add_segment", "Add a segment at the cursor", "Segments", True, short="Add seg"),
        Action("x", "split_segment", "Split the segment at the cursor", "Segments"),
        Action("m", "merge_segment", "Merge the selected segment with the next", "Segments"),
        Action("left_square_bracket", "move_end('start')", "Move the selected segment's start to the cursor",
               "Segments", False, "["),
        Action("right_square_bracket", "move_end('end')", "Move the selected segment's end to the cursor",
               "Segments", False, "]"),
        Action("delete,backspace", "delete_segment", "Delete the selected segment", "Segments", False,
               "delete / backspace"),
        Action("t", "toggle_mode", "Toggle the selected segment's mode (visual / gnss)", "Segments"),
        Action("e", "edit_note", "Edit the selected segment's note", "Segments"),
        Action("b", "build_map", "Build a visual map of the selected segment from a drive", "Drives", True,
               short="Build map"),
        VIEW_ACTION,
    ]

    def __init__(self) -> None:
        super().__init__(id="segments-pane")
        self.header = Static("", id="segments-help", classes="legend")
        self.table = SegmentsTable(id="table")
        self.strip = ChainageStrip(id="segments-strip")

    def compose(self) -> ComposeResult:
        yield self.header
        yield self.table
        yield Legend(strip_legend)
        yield self.strip

    def focus_target(self) -> Widget:
        return self.table

    def show_changes(self, changes: Change) -> None:
        s = self.session
        if changes & (Change.PROJECT | Change.SEGMENTS | Change.FORECAST | Change.SELECTION):
            rows = [(x.id, x.start_m, x.end_m, x.mode, x.source, s.segment_availability(x), x.note)
                    for x in s.ordered_segments]
            self.table.show(rows, s.selected_id)
            self.strip.set_data(s.strip_data())
        if changes & Change.CURSOR:
            self.strip.set_cursor(s.cursor_m)
        if changes & (Change.PROJECT | Change.SEGMENTS | Change.FORECAST | Change.SELECTION | Change.CURSOR):
            sel = s.selected_segment()
            where = (f"selected {sel.id} ({sel.start_m:.0f}-{sel.end_m:.0f} m, {sel.mode})" if sel
                     else "no segment selected")
            self.header.update(f"[bold]{where}[/]   cursor at {s.cursor_m:.1f} m   {KEYS_HELP}")

    # ------------------------------------------------------------------ edits
    def _edit(self, label: str, new_segments: list, select: str | None = None) -> None:
        self.changed(self.session.edit(label, new_segments, select), label)

    def _need_selected(self):
        seg = self.session.selected_segment()
        if seg is None:
            self.notify("no segment selected: move the cursor into one, or pick it in the table",
                        severity="warning", timeout=4)
        return seg

    def action_add_segment(self) -> None:
        s = self.session
        if s.samples is None:
            return
        with reported(self, "add"):
            new, seg_id = _edits().add_at(s.segments, s.cursor_m, s.settings, float(s.samples.chainage_m[-1]))
            self._edit(f"added {seg_id} at {s.cursor_m:.0f} m", new, seg_id)

    def action_split_segment(self) -> None:
        s = self.session
        seg = s.segment_at_cursor()
        if seg is None:
            self.notify("the cursor is not inside a segment", severity="warning", timeout=4)
            return
        with reported(self, "split"):
            new, new_id = _edits().split_at(s.segments, seg.id, s.cursor_m)
            self._edit(f"split {seg.id} at {s.cursor_m:.0f} m into {seg.id} and {new_id}", new, seg.id)

    def action_merge_segment(self) -> None:
        seg = self._need_selected()
        if seg is not None:
            with reported(self, "merge"):
                new, merged = _edits().merge_next(self.session.segments, seg.id)
                self._edit(f"merged {merged} into {seg.id}", new, seg.id)

    def action_move_end(self, which: str) -> None:
        seg = self._need_selected()
        if seg is not None:
            s = self.session
            with reported(self, "move"):
                new = _edits().move_end(s.segments, seg.id, which, s.cursor_m)
                self._edit(f"moved the {which} of {seg.id} to {s.cursor_m:.0f} m", new, seg.id)

    def action_delete_segment(self) -> None:
        seg = self._need_selected()
        if seg is not None:
            with reported(self, "delete"):
                self._edit(f"deleted {seg.id}", _edits().delete(self.session.segments, seg.id))

    def action_toggle_mode(self) -> None:
        seg = self._need_selected()
        if seg is not None:
            mode = "gnss" if seg.mode == "visual" else "visual"
            with reported(self, "mode"):
                self._edit(f"{seg.id} mode -> {mode}", _edits().set_mode(self.session.segments, seg.id, mode), seg.id)

    def action_edit_note(self) -> None:
        from geoloc_studio.app.screens.prompt import PromptScreen

        seg = self._need_selected()
        if seg is None:
            return

        def done(text: str | None) -> None:
            if text is not None and text != seg.note:
                with reported(self, "note"):
                    self._edit(f"note of {seg.id} edited", _edits().set_note(self.session.segments, seg.id, text), seg.id)

        self.app.push_screen(PromptScreen(f"Note for {seg.id} ({seg.start_m:.0f}-{seg.end_m:.0f} m)", seg.note), done)

    # ------------------------------------------------------------------ map builds
    def viewer_segment(self) -> str | None:
        seg = self.session.selected_segment() or self.session.segment_at_cursor()
        return seg.id if seg is not None else None

    def action_build_map(self) -> None:
        with reported(self, "build map"):
            self._ask_for_build()

    def _ask_for_build(self) -> None:
        from geoloc_studio.app.screens.build import BuildScreen
        from geoloc_studio.drives.project_drives import best_drive_for

        s = self.session
        if s.project is None:
            self.notify("open a project first", severity="warning")
            return
        seg = self._need_selected()
        if seg is None:
            return
        blocker = s.build_blocker(seg)
        if blocker is not None:
            self.notify(blocker, severity="warning", timeout=6)
            return
        readable = s.readable_drives()
        rows = {r.drive: r for r in s.coverage([seg])}
        default = best_drive_for(seg.id, list(rows.values()), [d.name for d in readable])
        choices = []
        for d in readable:
            r = rows.get(d.name)
            if r is None or r.frames == 0:
                text = f"{d.name}: no frames in {seg.id} ± margin (the build will fail)"
            else:
                text = f"{d.name}: {r.frames} frames in {seg.id} ± margin, {r.covered_share:.0%} of it covered"
            choices.append((d.name, text + ("   ← default" if d.name == default else "")))

        def chosen(name: str | None) -> None:
            if name:
                self.post_message(BuildRequested(seg.id, name))

        title = f"Build a visual map of {seg.id} ({seg.start_m:.0f}-{seg.end_m:.0f} m) from"
        self.app.push_screen(BuildScreen(title, choices, default), chosen)
