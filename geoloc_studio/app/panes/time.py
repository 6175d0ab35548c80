"""The Time tab: the cursor sample over the whole forecast window (usable satellites stacked by
constellation, PDOP, fix or not) and the selected segment's share with a fix (when to drive it).

The series come from ``forecast.timeofday`` through the session, computed once per forecast; a
cursor move only indexes into them and redraws the charts of the visible tab.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from textual import events
from textual.app import ComposeResult
from textual.widget import Widget
from textual.widgets import Static

from geoloc_studio.app.actions import Action
from geoloc_studio.app.palette import Palette, markup
from geoloc_studio.app.panes.cursor import CursorPane, epoch_actions
from geoloc_studio.app.panes.route import dop_text
from geoloc_studio.app.panes.sky import no_fix_reason
from geoloc_studio.app.session import CONSTELLATION_KEYS, Change, Session
from geoloc_studio.app.widgets.time_chart import TimeChart
from geoloc_studio.app.workers import reported

if TYPE_CHECKING:
    import numpy as np

NAMES = {"gps": "GPS", "galileo": "Galileo", "glonass": "GLONASS", "beidou": "BeiDou", "qzss": "QZSS"}


def _hm(t: np.datetime64) -> str:
    return str(t.astype("datetime64[m]"))[11:16]


def sample_title(s: Session) -> str:
    import numpy as np
    x = s.sample_series()
    f = s.forecast
    e = int(np.clip(s.epoch, 0, f.n_epochs - 1))
    now = ("[bold green]fix[/]" if x.fix[e]
           else f"[bold red]no fix[/] ({no_fix_reason(s, int(x.total[e]), float(x.pdop[e]))})")
    return (f"[bold]cursor {x.chainage_m:.0f} m[/] over the window: a fix {x.fix_share:.0%} of the time.  "
            f"[bold]▼ {_hm(f.times_utc[e])} UTC[/] {int(x.total[e])} usable, PDOP {dop_text(float(x.pdop[e])).replace('-', 'none')}: {now}")


def legend(s: Session, width: int, p: Palette) -> str:
    """The chart's key in the chart's colours; below 100 columns in one line with the constellations' letters."""
    x = s.sample_series()
    short = width < 100
    bands = " ".join(f"[{markup(p.constellation(c))}]■[/]{CONSTELLATION_KEYS.get(c, c) if short else NAMES.get(c, c)}"
                     for c in x.constellations)
    text, threshold, cursor = markup(p.text), markup(p.threshold), markup(p.cursor)
    fix = f"[{text} on {markup(p.gnss_shade)}]fix[/] [{text} on {markup(p.visual_shade)}]no fix[/]"
    if short:
        return (f"{bands} [bold {text}]━[/]PDOP [{threshold}]┄[/]min {x.min_satellites} [{text}]┄[/]PDOP {x.max_pdop:g} "
                f"{fix} [{cursor}]▼[/][dim], .  v export[/]")
    return (f"usable: {bands}  [bold {text}]━[/]PDOP (right)  [{threshold}]┄[/]min {x.min_satellites} sats  "
            f"[{text}]┄[/]max PDOP {x.max_pdop:g}  {fix}  [{cursor}]▼[/][dim] time , .  v export[/]")


def segment_title(s: Session) -> str:
    seg = s.selected_segment()
    if seg is None:
        return "[dim]no segment selected: n / p go to one, g jumps to an id (e.g. seg-001)[/]"
    from geoloc_studio.forecast.timeofday import window_text

    x = s.segment_series(seg)
    f = s.forecast
    first, stop = x.best_window()
    share = float(x.share_fix[first]) if stop > first else 0.0
    open_h = float(x.all_fix.sum()) * float(s.settings.step_s) / 3600.0
    if share >= 1.0 - 1e-9:
        best = f"best [bold green]{window_text(f.times_utc, first, stop)}[/], GNSS over all of it ({open_h:.1f} h in all)"
    elif share > 0:
        best = f"[bold red]never GNSS over all of it[/]; at best {share:.0%} of it {window_text(f.times_utc, first, stop)}"
    else:
        best = "[bold red]no fix in it at any time[/]"
    return f"[bold]{seg.id}[/] {seg.start_m:.0f}-{seg.end_m:.0f} m ({seg.mode}), share with a fix: {best}"


class TimePane(CursorPane):
    ACTIONS = [
        *epoch_actions("Time marker", "Time"),
        Action("v", "export_time", "Export the time-of-day charts (SVG + PNG)", "Time", True, short="Export"),
    ]

    def __init__(self) -> None:
        super().__init__(id="time-pane")
        self.sample_head = Static("", id="time-sample-head", classes="info")
        self.sample_chart = TimeChart(id="time-sample")
        self.legend = Static("", id="time-legend", classes="legend")
        self.segment_head = Static("", id="time-segment-head", classes="info")
        self.segment_chart = TimeChart(id="time-segment")

    def compose(self) -> ComposeResult:
        yield self.sample_head
        yield self.sample_chart
        yield self.legend
        yield self.segment_head
        yield self.segment_chart

    def focus_target(self) -> Widget:
        return self.sample_chart

    _pending = Change.NONE  # what changed while another tab was shown

    def show_changes(self, changes: Change) -> None:
        from geoloc_studio.app.time_drawing import SampleChart, SegmentChart
        if not changes & (Change.PROJECT | Change.SEGMENTS | Change.FORECAST | Change.CURSOR | Change.SELECTION
                          | Change.SKY):
            return
        # A key on another tab should not pay for this one: redraw when it is shown.
        if self.studio.main.tabs.active != self.TAB:
            self._pending |= changes
            return
        self._pending = Change.NONE
        s = self.session
        if s.sample_series() is None:
            for w in (self.sample_head, self.legend, self.segment_head):
                w.update("")
            self.sample_chart.set_chart(None)
            self.segment_chart.set_chart(None, "no forecast yet: press f to run it")
            return
        self.sample_head.update(sample_title(s))
        self.sample_chart.set_chart(SampleChart(s.sample_series(), s.epoch))
        if changes & (Change.PROJECT | Change.FORECAST | Change.SEGMENTS | Change.SKY):  # SKY: also a new theme
            self.legend.update(legend(s, self.size.width, self.sample_chart.palette))
        seg = s.selected_segment()
        self.segment_head.update(segment_title(s))
        if seg is None:
            self.segment_chart.set_chart(None, "no segment selected")
        else:
            self.segment_chart.set_chart(SegmentChart(s.segment_series(seg), s.epoch, seg.id))

    def on_show(self, event: events.Show) -> None:
        if self._pending:
            self.show_changes(self._pending)

    def on_resize(self, event: events.Resize) -> None:
        if self.session.sample_series() is not None:
            self.legend.update(legend(self.session, event.size.width, self.sample_chart.palette))

    def action_epoch(self, n: int) -> None:
        self.changed(self.session.set_epoch(self.session.epoch + n))

    def action_export_time(self) -> None:
        s = self.session
        if s.forecast is None or s.project is None:
            self.notify("run the forecast first (f)", severity="warning")
            return
        with reported(self, "time-of-day export"):
            svg = s.export_time_of_day()
            self.report("done", f"exported {s.project.relative(svg)} and .png")
