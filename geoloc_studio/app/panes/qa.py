"""The QA tab: the QA report's table and verdicts (``geoloc_studio.qa``), run in a worker;
a key writes and opens the HTML report."""

from __future__ import annotations

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.widget import Widget
from textual.widgets import DataTable, Static

from geoloc_studio.app.actions import Action
from geoloc_studio.app.panes.base import Pane
from geoloc_studio.app.session import Change

VERDICT_STYLE = {"ready": "bold green", "needs work": "bold red"}


class QaPane(Pane):
    ACTIONS = [
        Action("r", "run_qa", "Run the QA checks (map packs, relocalisation, forecast vs drives)", "QA", True,
               short="Run QA"),
        Action("o", "open_report", "Write the HTML report and open it in the browser", "QA", True,
               short="Open report"),
    ]
    WORKER_LABELS = {"qa_run": "QA run failed"}

    def __init__(self) -> None:
        super().__init__(id="qa-pane")
        self.status = Static("press r to run the QA checks", id="qa-status")
        self.table = DataTable(id="qa-table", cursor_type="row", zebra_stripes=True)
        self.details = Static("", id="qa-details")
        self.report_obj = None  # the last geoloc_studio.qa.QaReport
        self.paths: dict | None = None  # where it was written
        self._open_after = False

    def compose(self) -> ComposeResult:
        yield self.status
        yield self.table
        yield self.details

    def focus_target(self) -> Widget:
        return self.table

    def show_changes(self, changes: Change) -> None:
        if changes & Change.PROJECT:
            self.report_obj, self.paths = None, None
            self.table.clear(columns=True)
            self.details.update("")
            self.status.update("press r to run the QA checks" if self.session.project is not None else "no project")
        elif changes & (Change.SEGMENTS | Change.JOBS | Change.FORECAST) and self.report_obj is not None:
            self.status.update(Text("the project changed since the last QA run: press r to run it again", "yellow"))

    # ------------------------------------------------------------------ running
    def action_run_qa(self) -> None:
        if self.session.project is None:
            self.report("warning", "open a project first")
            return
        self.status.update(Text("running the QA checks ...", "yellow"))
        self._run(self.session.project.root)

    @work(thread=True, exclusive=True, name="qa_run", exit_on_error=False)
    def _run(self, root):
        from geoloc_studio.qa import build_report, write_report

        report = build_report(root)
        return report, write_report(report)

    def qa_run_done(self, outcome) -> None:
        report, paths = outcome
        self.report_obj, self.paths = report, paths
        self._show(report)
        self.report("info", f"QA: {report.verdict}; report {paths['html']}", notify=False)
        if self._open_after:
            self._open_after = False
            self._open()

    def qa_run_failed(self, text: str, cancelled: bool) -> None:
        self._open_after = False
        self.status.update(Text(f"QA run failed: {text}", "bold red"))

    def _show(self, report) -> None:
        from geoloc_studio.qa.text import SUMMARY_HEADER, confusion_summary, summary_row

        self.status.update(Text.assemble("project verdict: ", (report.verdict, VERDICT_STYLE[report.verdict]),
                                         f"   ({report.created_utc}; o opens the HTML report)"))
        self.table.clear(columns=True)
        self.table.add_columns(*SUMMARY_HEADER)
        for seg in report.segments:
            cells = summary_row(seg)
            cells[-1] = Text(cells[-1], VERDICT_STYLE[seg.verdict])
            self.table.add_row(*cells, key=seg.id)
        lines = []
        for seg in report.segments:
            lines.append(Text.assemble((seg.id, "bold"), ": ", (seg.verdict, VERDICT_STYLE[seg.verdict])))
            lines += [Text(f"  - {r}", "red") for r in seg.reasons] + [Text(f"  · {n}", "dim") for n in seg.notes]
        for c in report.drives:
            if c.status == "compared":
                lines.append(Text(confusion_summary(c)))
            else:
                lines.append(Text(f"forecast vs drive {c.drive}: {c.message}", "dim"))
        if not report.forecast.get("available"):
            lines.append(Text(f"forecast vs drives: {report.forecast['message']}", "yellow"))
        lines += [Text(f"warning: {w}", "yellow") for w in report.warnings]
        self.details.update(Text("\n").join(lines) if lines else "no visual segments")

    # ------------------------------------------------------------------ the HTML report
    def action_open_report(self) -> None:
        if self.paths is None:
            self._open_after = True
            self.action_run_qa()
            return
        self._open()

    def _open(self) -> None:
        import webbrowser

        uri = self.paths["html"].resolve().as_uri()
        if not webbrowser.open(uri):
            self.report("warning", f"no browser to open here: the report is {self.paths['html']}")
        else:
            self.report("info", f"opened {uri}", notify=False)
