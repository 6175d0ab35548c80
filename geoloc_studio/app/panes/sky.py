"""The Sky tab: the donut at the cursor (horizon mask, satellite tracks), what is usable now, the time bar."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widget import Widget
from textual.widgets import Static

from geoloc_studio.app.actions import Action
from geoloc_studio.app.palette import Palette, rgb_hex
from geoloc_studio.app.panes.cursor import CursorPane, epoch_actions
from geoloc_studio.app.panes.route import dop_text
from geoloc_studio.app.session import CONSTELLATION_KEYS, TRACK_HALF_SPAN_S, Change, Session
from geoloc_studio.app.widgets.legend import Legend
from geoloc_studio.app.widgets.sky_donut import SkyDonut
from geoloc_studio.app.widgets.time_scrubber import TimeScrubber
from geoloc_studio.app.workers import reported


def sky_legend(p: Palette) -> str:
    return (
        f"rim 0°, centre 90°, N up, E right   [on {rgb_hex(p.mask)}] horizon mask [/]  [on {rgb_hex(p.no_dsm)}] no DSM [/]  "
        f"solid: usable  [{rgb_hex(p.unknown)}]dotted[/]: blocked / below cut-off   ● usable now  "
        f"[{rgb_hex(p.visual)}]○[/] blocked now   time bar: [on {rgb_hex(p.gnss_shade_sel)}] fix [/] "
        f"[on {rgb_hex(p.visual_shade_sel)}] no fix [/]   [dim], . time  G E R C J constellations  v export[/]"
    )


def present_constellations(s: Session) -> list[str]:
    """The constellations this project has (in the forecast, else in its settings), in key order."""
    import numpy as np
    f = s.forecast
    have = set(np.asarray(f.sat_constellation).astype(str)) if f is not None else set(s.settings.constellations if s.settings else ())
    return [c for c in CONSTELLATION_KEYS if c in have]


def toggles_text(s: Session, p: Palette) -> str:
    toggles = "\n".join(
        f"  [bold]{CONSTELLATION_KEYS[c]}[/] [{'green' if c in s.shown else 'dim'}]{'■ shown ' if c in s.shown else '□ hidden'}[/] "
        f"[{rgb_hex(p.constellation(c))}]●━[/] {c}"
        for c in present_constellations(s)
    )
    span = "the whole time window" if s.whole_window else f"±{TRACK_HALF_SPAN_S / 3600:g} h around the marker"
    return f"\n[bold]constellations[/] (press the letter; track colour):\n{toggles}\n\ntracks: {span} [dim](w toggles)[/]"


def sky_lines(s: Session) -> list[str]:
    """What the antenna sees at the cursor and the marker epoch, per constellation."""
    import numpy as np
    f, tracks = s.forecast, s.sky_tracks()
    if f is None or s.samples is None or tracks is None:
        return ["[dim]no forecast yet: press f to run it[/]"]
    _, el, usable = tracks
    i, e = s.cursor, s.epoch
    cutoff = float(s.settings.elevation_cutoff_deg)
    const = np.asarray(f.sat_constellation).astype(str)
    t = str(f.times_utc[e].astype("datetime64[m]")).replace("T", " ")
    lines = [
        f"[bold]sample {i + 1}[/] at {s.cursor_m:.1f} m",
        f"[bold]{t} UTC[/]  (epoch {e + 1} of {f.n_epochs})",
        "",
        "constellation   usable  blocked",
    ]
    n_shown = 0
    for c in present_constellations(s):
        sel = const == c
        above = sel & (el[:, e] > cutoff)
        n_use = int((usable[:, e] & sel).sum())
        if c in s.shown:
            n_shown += n_use
            lines.append(f"{c:<14} {n_use:>7d}  {int(above.sum()) - n_use:>7d}")
        else:
            lines.append(f"[dim]{c:<14} {'hidden':>7}[/]")
    n_all = int(f.usable[i, e])
    fix = bool(s.fix(i)[e])
    lines += [f"{'shown':<14} {n_shown:>7d}"]
    if n_shown != n_all:
        lines.append(f"[dim]{'all (the fix)':<14} {n_all:>7d}[/]")
    lines += [
        "",
        f"PDOP {dop_text(f.pdop[i, e])}  HDOP {dop_text(f.hdop[i, e])}  VDOP {dop_text(f.vdop[i, e])}",
        "[bold green]fix: GNSS usable now[/]" if fix else f"[bold red]no fix now[/]: {no_fix_reason(s, n_all, float(f.pdop[i, e]))}",
        f"availability over the window {f.availability[i]:.0%}",
        f"sky-view factor {float(f.sky_view_factor[i]):.2f}",
    ]
    return lines


def no_fix_reason(s: Session, usable: int, pdop: float) -> str:
    """Which rule of a fix fails (the same rule as the forecast's availability)."""
    import numpy as np
    need, max_pdop = int(s.settings.min_satellites), float(s.settings.max_pdop)
    if usable < need:
        return f"{usable} usable, {need} needed"
    if not np.isfinite(pdop):
        return "the geometry gives no PDOP"
    return f"PDOP {pdop:.1f} above the limit {max_pdop:g}"


class SkyPane(CursorPane):
    ACTIONS = [
        *epoch_actions("Time", "Sky"),
        Action("G", "toggle_constellation('gps')", "Show/hide GPS", "Sky"),
        Action("E", "toggle_constellation('galileo')", "Show/hide Galileo", "Sky"),
        Action("R", "toggle_constellation('glonass')", "Show/hide GLONASS", "Sky"),
        Action("C", "toggle_constellation('beidou')", "Show/hide BeiDou", "Sky"),
        Action("J", "toggle_constellation('qzss')", "Show/hide QZSS", "Sky"),
        Action("w", "toggle_window", "Tracks: whole time window / one hour either side", "Sky"),
        Action("v", "export_sky", "Export the sky plot (SVG + PNG)", "Sky"),
    ]

    def __init__(self) -> None:
        super().__init__(id="sky-pane")
        self.donut = SkyDonut(id="donut")
        self.info = Static("", id="sky-info", classes="info")
        self.toggles = Static("", id="sky-toggles", classes="info")
        self.scrubber = TimeScrubber(id="scrubber")

    def compose(self) -> ComposeResult:
        with Horizontal(id="sky-top"):
            yield self.donut
            with Vertical(id="sky-side"):
                yield self.info
                yield self.toggles
        yield Legend(sky_legend)
        yield self.scrubber

    def focus_target(self) -> Widget:
        return self.donut

    def show_changes(self, changes: Change) -> None:
        if not changes & (Change.PROJECT | Change.SEGMENTS | Change.FORECAST | Change.CURSOR | Change.SKY):
            return
        s = self.session
        data = s.donut_data()
        self.donut.set_data(data)
        if data is None:
            self.scrubber.set_data(None, None, 0)
        else:
            self.scrubber.set_data(s.forecast.times_utc, s.fix(s.cursor), s.epoch)
        self.toggles.update(toggles_text(s, self.donut.palette))
        self.info.update("\n".join(sky_lines(s)))

    def action_epoch(self, n: int) -> None:
        self.changed(self.session.set_epoch(self.session.epoch + n))

    def action_toggle_window(self) -> None:
        self.changed(self.session.toggle_window())

    def action_toggle_constellation(self, name: str) -> None:
        self.changed(self.session.toggle_constellation(name))

    def action_export_sky(self) -> None:
        s = self.session
        if s.forecast is None or s.project is None:
            self.notify("run the forecast first (f)", severity="warning")
            return
        with reported(self, "sky export"):
            svg = s.export_sky()
            self.report("done", f"exported {s.project.relative(svg)} and .png")
