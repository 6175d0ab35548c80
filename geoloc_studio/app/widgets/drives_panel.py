"""The project's drives (what each file holds), which segments each covers, and adding a drive."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.widgets import Button, DataTable, Input, Label, ProgressBar, Static

from geoloc_studio.app.messages import DriveChosen
from geoloc_studio.app.palette import DARK, Palette, palette_for, rgb_hex
from geoloc_studio.app.widgets import css_beside
from geoloc_studio.app.widgets.keyed_table import KeyedTable

# What tells drives apart comes first: at 80 columns the last columns are off-screen (they fell off
# when the file path came second).
DRIVE_COLUMNS = ("drive", "frames", "GNSS fixes", "time span (UTC)", "size", "file")
# Below this many columns the fix shares drop their labels (the legend above names the colours)
# and the time span its year and seconds, so that at 80 the size and the file's start still show.
COMPACT_BELOW_COLUMNS = 120
# How the fix statuses read in the table, with the status whose colour the map draws them in.
STATUS_LABELS = {"GBAS/RTK": ("RTK", 2), "SBAS/float": ("float", 1), "fix": ("single", 0), "no fix": ("none", -1)}


def _size(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n / 1e3:.0f} kB"


def _span(info, compact: bool = False) -> str:
    if not info.start_utc:
        return "-"
    start = info.start_utc.replace("T", " ")
    start = start[5:16] if compact else start[:19]
    return f"{start} +{info.duration_s:.0f} s"


def fix_summary(shares: dict[str, float], p: Palette = DARK, compact: bool = False) -> Text:
    out = Text()
    for name, share in shares.items():
        label, status = STATUS_LABELS.get(name, (name, None))
        if out:
            out.append(" " if compact else "  ")
        out.append("■" if compact else "■ ", style=rgb_hex(p.track[status]) if status is not None else "")
        out.append(f"{share:.0%}" if compact and status is not None else f"{label} {share:.0%}")
    return out if out else Text("no GNSS", style="yellow")


class DrivesTable(KeyedTable):
    """Up/down pick the drive whose track the route map draws."""

    def __init__(self, *, id: str | None = None):
        super().__init__(id=id)
        self._shown: tuple[list, bool] | None = None  # the drives and whether drawn compact

    def on_mount(self) -> None:
        self.add_columns(*DRIVE_COLUMNS)

    def on_resize(self) -> None:
        if self._shown is not None and self._shown[1] != self._compact():
            key = self.row_keys[self.cursor_row] if 0 <= self.cursor_row < len(self.row_keys) else None
            self.show(self._shown[0], key)

    def _compact(self) -> bool:
        return self.app.size.width < COMPACT_BELOW_COLUMNS

    def chosen(self, key: str, by_enter: bool) -> DriveChosen:
        return DriveChosen(key)

    def show(self, drives, selected: str | None) -> None:
        compact = self._compact()
        self._shown = (list(drives), compact)
        self.clear(columns=True)
        self.add_columns(*DRIVE_COLUMNS)
        self.start_rows()
        p = palette_for(self.app.current_theme.dark, self.app.theme_variables)
        for d in self._shown[0]:
            name = Text(d.name, style="bold")
            if not d.exists:
                row = (name, Text("missing", style="bold red"), "-", "-", "-", Text(d.path, style="bold red"))
            elif d.info is None:
                row = (name, Text("unreadable", style="bold red"), "-", "-", _size(d.bytes), d.path)
            else:
                row = (name, str(d.frames), fix_summary(d.status_shares(), p, compact), _span(d.info, compact),
                       _size(d.bytes), d.path)
            self.add_keyed_row(d.name, *row)
        self.select(selected)


class DrivesPanel(Vertical):
    DEFAULT_CSS = css_beside(__file__)

    class AddRequested(Message):
        """The user asked to add the MCAP file at ``path`` as a drive (``name``: None = the file's)."""

        def __init__(self, path: str, name: str | None):
            super().__init__()
            self.path = path
            self.name = name

    def __init__(self, *, id: str | None = None):
        super().__init__(id=id)
        self.help_line = Static("", id="drives-help", classes="legend")
        self.table = DrivesTable(id="drives-table")
        self.problems = Static("", id="drives-problems")
        self.progress_row = Horizontal(id="drives-progress-row")
        self.bar = ProgressBar(total=1.0, show_eta=False, id="drives-progress")
        self.status_line = Label("", id="drives-status")
        self.coverage_title = Static("", id="coverage-title", classes="legend")
        self.coverage_table = DataTable(id="coverage-table", cursor_type="none", zebra_stripes=True)
        self.add_path = Input(placeholder="add a drive: .mcap path", id="drive-add-path")
        self.add_name = Input(placeholder="name (default: file name)", id="drive-add-name")

    def compose(self) -> ComposeResult:
        yield self.help_line
        yield self.table
        yield self.problems
        with self.progress_row:
            yield self.bar
            yield self.status_line
        yield self.coverage_title
        yield self.coverage_table
        with Horizontal(id="drive-add-row"):
            yield self.add_path
            yield self.add_name
            yield Button("Add drive", id="drive-add", variant="primary")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        self._add()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self._add()

    def _add(self) -> None:
        path = self.add_path.value.strip()
        name = self.add_name.value.strip()
        if not path:
            self.app.notify("type the path of an MCAP file first", severity="warning", timeout=4)
            return
        self.post_message(self.AddRequested(path, name or None))

    def clear_add(self) -> None:
        self.add_path.value = ""
        self.add_name.value = ""

    def progress(self, fraction: float | None, text: str, style: str = "") -> None:
        """``fraction`` None hides the bar (idle); the line goes when there is nothing to say."""
        self.progress_row.display = fraction is not None or bool(text)
        bar = self.bar
        bar.display = fraction is not None
        if fraction is not None:
            bar.update(progress=max(0.0, min(fraction, 1.0)))
        self.status_line.update(Text(text, style=style))

    def show(self, drives, selected: str | None, problems: list[tuple[str, str]], track_shown: bool) -> None:
        """``problems``: (drive name, what is wrong and what to do) for missing or unreadable files."""
        self.table.show(drives, selected)
        if drives:
            p = palette_for(self.app.current_theme.dark, self.app.theme_variables)
            track = "shown" if track_shown else "hidden"
            self.help_line.update(
                f"[bold]{len(drives)} drive(s)[/]   ↑ ↓ pick the drive whose GNSS track the Route map draws "
                f"(track {track}: [bold]d[/] toggles)   track dots: "
                + "  ".join(f"[{rgb_hex(p.track[k])}]■[/] {label}" for label, k in STATUS_LABELS.values())
            )
        else:
            self.help_line.update(
                "[bold]no drives yet[/]: add a recorded MCAP file below (the same as `geoloc-studio drive add`)"
            )
        body = Text()
        for name, text in problems:
            if body:
                body.append("\n")
            body.append("✖ ", style="bold red")
            body.append(f"{name}: ", style="bold")
            body.append(text)
        self.problems.update(body)
        self.problems.display = bool(problems)

    def coverage(self, drive_names: list[str], rows: list[tuple], margin_m: float) -> None:
        """``rows``: (segment id, start_m, end_m, mode, {drive: (frames, covered share)}, build text)."""
        self.coverage_title.update(
            f"[bold]coverage[/]: frames of each drive inside each segment ± {margin_m:g} m margin "
            "(share of that stretch within 2 m of a frame)   [dim]b on the Segments tab builds a map[/]"
        )
        table = self.coverage_table
        table.clear(columns=True)
        table.add_columns("segment", "start m", "end m", "mode", *drive_names, "map build")
        for seg_id, start_m, end_m, mode, cells, build in rows:
            out = []
            for name in drive_names:
                frames, share = cells.get(name, (None, None))
                if frames is None:
                    out.append(Text("-", style="dim"))
                elif frames == 0:
                    out.append(Text("0", style="dim"))
                else:
                    style = "bold green" if share >= 0.95 else "yellow"
                    out.append(Text(f"{frames} ({share:.0%})", style=style))
            mode_txt = Text(mode, style="bold red" if mode == "visual" else "bold green")
            table.add_row(seg_id, f"{start_m:.1f}", f"{end_m:.1f}", mode_txt, *out, build)
