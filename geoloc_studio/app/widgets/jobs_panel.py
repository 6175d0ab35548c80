"""Map build jobs: status, stage, progress and elapsed time of each; the selected one's log and numbers."""

from __future__ import annotations

from rich.table import Table
from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import Label, ProgressBar, Static

from geoloc_studio.app.messages import JobChosen
from geoloc_studio.app.session import JobView
from geoloc_studio.app.widgets import css_beside
from geoloc_studio.app.widgets.keyed_table import KeyedTable

JOB_COLUMNS = ("job", "segment", "drive", "status", "progress", "stage", "elapsed")
STATUS_STYLES = {"queued": "dim", "running": "bold yellow", "done": "bold green", "failed": "bold red",
                 "cancelled": "yellow"}
BAR_CELLS = 20


def text_bar(fraction: float, status: str) -> Text:
    """A progress bar in a table cell: ``██████░░░░ 60%``."""
    f = max(0.0, min(fraction, 1.0))
    full = int(round(f * BAR_CELLS))
    colour = {"done": "green", "failed": "red", "cancelled": "yellow"}.get(status, "cyan")
    return Text.assemble(("█" * full, colour), ("░" * (BAR_CELLS - full), "grey35"), f" {f:4.0%}")


def elapsed_text(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    m, s = divmod(int(seconds), 60)
    return f"{m}:{s:02d}"


def _stage(j: JobView) -> str:
    if j.status == "done" and j.numbers:
        return f"{j.numbers.get('points', 0):,} points, {j.numbers.get('bytes', 0) / 1e6:.2f} MB → {j.numbers.get('map_pack', '')}"
    if j.status == "queued":
        return "waiting for the jobs before it"
    return j.message if j.status == "running" else (j.error or "")


def _clip(text: str, n: int) -> str:
    return text if len(text) <= n else text[: n - 1] + "…"


def _mb(n_bytes) -> str:
    return f"{n_bytes / 1e6:.3f} MB" if n_bytes else "-"


def numbers_table(numbers: dict) -> Table:
    grid = Table.grid(padding=(0, 2))
    grid.add_column(style="dim")
    grid.add_column(style="bold")
    rmse = numbers.get("georef_rmse_m")
    rows = [
        ("points", f"{numbers['points']:,}" if "points" in numbers else "-"),
        ("keyframes", f"{numbers['keyframes']:,}" if "keyframes" in numbers else "-"),
        ("tiles", f"{numbers['tiles']:,}" if "tiles" in numbers else "-"),
        ("size", f"{numbers['bytes'] / 1e6:.2f} MB" if "bytes" in numbers else "-"),
        ("per 100 m of segment", _mb(numbers.get("bytes_per_100m_segment"))),
        ("per 100 m mapped", _mb(numbers.get("bytes_per_100m"))),
        ("residual to GNSS", f"{rmse:.3f} m" if isinstance(rmse, (int, float)) else "-"),
        ("map pack", str(numbers.get("map_pack", "-"))),
    ]
    for k, v in rows:
        grid.add_row(k, v)
    return grid


class JobsTable(KeyedTable):
    def on_mount(self) -> None:
        self.add_columns(*JOB_COLUMNS)

    def chosen(self, key: int, by_enter: bool) -> JobChosen:
        return JobChosen(key)

    def show(self, jobs: list[JobView], elapsed: dict[int, float | None], selected: int | None) -> None:
        self.start_rows()
        for j in jobs:
            self.add_keyed_row(
                j.id, f"#{j.id}", j.segment_id, j.drive, Text(j.status, style=STATUS_STYLES.get(j.status, "")),
                text_bar(j.fraction, j.status), _clip(_stage(j), 60), elapsed_text(elapsed.get(j.id)),
            )
        self.select(selected)


class JobsPanel(Vertical):
    DEFAULT_CSS = css_beside(__file__)

    def __init__(self, *, id: str | None = None):
        super().__init__(id=id)
        self.table = JobsTable(id="jobs-table")
        self.title_line = Label("no map builds yet", id="job-title")
        self.bar = ProgressBar(total=1.0, show_eta=False, id="job-progress")
        self.numbers = Static("", id="job-numbers")
        self.log_box = Static("", id="job-log")

    def compose(self) -> ComposeResult:
        yield Static(
            "[bold]map builds[/]: [bold]b[/] on the Segments tab queues one for the selected visual segment; "
            "jobs run one after another in the background   [dim]↑ ↓ pick a job  ctrl+x (or delete) cancels it[/]",
            id="jobs-help", classes="legend",
        )
        yield self.table
        with Vertical(id="job-detail"):
            yield self.title_line
            yield self.bar
            yield self.numbers
            yield self.log_box

    def show(self, jobs: list[JobView], elapsed: dict[int, float | None], selected: int | None) -> None:
        self.table.show(jobs, elapsed, selected)
        job = next((j for j in jobs if j.id == selected), None)
        title, bar, numbers, log = self.title_line, self.bar, self.numbers, self.log_box
        if job is None:
            title.update(Text("no map builds yet", style="dim"))
            bar.display = False
            numbers.update("")
            log.update("")
            return
        bar.display = True
        bar.update(progress=max(0.0, min(job.fraction, 1.0)))
        title.update(Text.assemble(
            (f"job #{job.id}  {job.title or f'{job.segment_id} from drive {job.drive}'}  ", "bold"),
            (job.status, STATUS_STYLES.get(job.status, "")), f"   elapsed {elapsed_text(elapsed.get(job.id))}",
        ))
        if job.status == "done" and not job.numbers:  # a cluster run: its message holds its numbers
            numbers.update(Text(job.message))
        elif job.status == "done":
            numbers.update(numbers_table(job.numbers))
        elif job.error:
            numbers.update(Text(f"✖ {job.error}", style="bold red" if job.status == "failed" else "yellow"))
        else:
            numbers.update(Text(job.message or "waiting for the jobs before it", style="dim"))
        body = Text(f"log: {job.log_path or '-'}\n", style="dim")
        body.append("\n".join(job.log_tail))
        log.update(body)
