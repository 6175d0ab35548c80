"""The Route tab: the map (DSM, route by mode, drive track), a small sky donut, the chainage strip."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widget import Widget
from textual.widgets import Static

from geoloc_studio.app.actions import Action
from geoloc_studio.app.palette import TRACK_NAMES, Palette, rgb_hex
from geoloc_studio.app.panes.cursor import CursorPane
from geoloc_studio.app.session import Change, Session
from geoloc_studio.app.widgets.chainage_strip import ChainageStrip
from geoloc_studio.app.widgets.legend import Legend
from geoloc_studio.app.widgets.route_map import RouteMap
from geoloc_studio.app.widgets.sky_donut import SkyDonut


def map_legend(p: Palette) -> str:
    c = {k: rgb_hex(v) for k, v in p.meanings().items()}
    return (
        f"[bold {c['gnss']}]━[/] GNSS  [bold {c['visual']}]━[/] visual  [{c['unknown']}]━[/] not forecast / unknown  "
        f"[bold {c['cursor']}]◯[/] cursor   buildings: {'brighter' if p.dark else 'darker'} = taller   drive track: "
        + " ".join(f"[{c[f'track {k}']}]●[/] {TRACK_NAMES[k]}" for k in (2, 1, 0, -1))
        + "   [dim]←/→ cursor  n/p segment  g go to  / notes  +/- zoom  h j k l or drag: pan  0 fit  d track[/]"
    )


def strip_legend(p: Palette) -> str:
    c = {k: rgb_hex(v) for k, v in p.meanings().items()}
    return (
        f"usable satellites along the route: [{c['worst']}]━[/] worst epoch ([{c['visual']}]red[/] below the minimum)  "
        f"[{c['mean']}]━[/] mean  [{c['threshold']}]┄[/] minimum for a fix  "
        f"[on {rgb_hex(p.visual_shade)}] visual segment [/]  [{c['cursor']}]│[/] cursor"
    )


def cursor_lines(s: Session) -> list[str]:
    """Where the cursor is and what the forecast says there (the Route tab's side panel)."""
    samples, f, i = s.samples, s.forecast, s.cursor
    seg = s.segment_at_cursor()
    lines = [
        f"[bold]cursor[/] {s.cursor_m:.1f} m  (sample {i + 1} of {len(samples.chainage_m)})",
        f"E {samples.x_m[i]:.1f}  N {samples.y_m[i]:.1f}",
        (f"in [bold {'red' if seg.mode == 'visual' else 'green'}]{seg.id}[/] {seg.mode} ({seg.source}) "
         f"{seg.start_m:.0f}-{seg.end_m:.0f} m") if seg else "not in a segment",
    ]
    if f is None:
        return [*lines, "[dim]no forecast yet: press f[/]"]
    t = str(f.times_utc[s.epoch].astype("datetime64[m]")).replace("T", " ")
    incomplete = "   [yellow]DSM incomplete here[/]" if bool(f.unknown[i]) else ""
    return [
        *lines,
        f"availability {f.availability[i]:.0%}   usable worst {int(f.min_usable[i])} / mean {float(f.mean_usable[i]):.1f}",
        f"sky-view factor {float(f.sky_view_factor[i]):.2f}{incomplete}",
        f"[bold]{t} UTC[/]  usable {int(f.usable[i, s.epoch])}  PDOP {dop_text(f.pdop[i, s.epoch])}",
    ]


def dop_text(value: float) -> str:
    import numpy as np

    return "-" if not np.isfinite(value) else f"{value:.1f}"


class RoutePane(CursorPane):
    ACTIONS = [
        Action("plus,equals_sign", "zoom(2.0)", "Zoom in", "Map", False, "+ / ="),
        Action("minus", "zoom(0.5)", "Zoom out", "Map", False, "-"),
        Action("0", "fit_map", "Fit the whole route", "Map"),
        Action("c", "centre_map", "Centre the map on the cursor", "Map"),
        Action("h,ctrl+left", "pan(-8,0)", "Pan west", "Map", False, "h / ctrl+←"),
        Action("l,ctrl+right", "pan(8,0)", "Pan east", "Map", False, "l / ctrl+→"),
        Action("k,ctrl+up", "pan(0,4)", "Pan north", "Map", False, "k / ctrl+↑"),
        Action("j,ctrl+down", "pan(0,-4)", "Pan south", "Map", False, "j / ctrl+↓"),
    ]

    def __init__(self) -> None:
        super().__init__(id="route-pane")
        self.route_map = RouteMap(id="map")
        self.mini_donut = SkyDonut(id="mini-donut")
        self.info = Static("", id="route-info", classes="info")
        self.strip = ChainageStrip(id="strip")

    def compose(self) -> ComposeResult:
        with Horizontal(id="route-top"):
            with Vertical(id="route-map-box"):
                yield self.route_map
                yield Legend(map_legend, id="map-legend")
            with Vertical(id="route-side"):
                yield self.mini_donut
                yield self.info
        yield Legend(strip_legend)
        yield self.strip

    def focus_target(self) -> Widget:
        return self.route_map

    def show_changes(self, changes: Change) -> None:
        s = self.session
        if changes & (Change.PROJECT | Change.SEGMENTS | Change.FORECAST):
            self.route_map.set_layers(s.data.raster, s.route_layer())
            self.strip.set_data(s.strip_data())
        elif changes & Change.SELECTION:
            self.strip.set_data(s.strip_data())
        if changes & Change.RASTER and not changes & (Change.PROJECT | Change.SEGMENTS | Change.FORECAST):
            self.route_map.set_layers(s.data.raster, s.route_layer())
        if changes & (Change.PROJECT | Change.DRIVES):
            self.route_map.set_track(s.track_layer())
        if changes & Change.CURSOR:
            self.route_map.set_cursor(s.cursor)
            self.strip.set_cursor(s.cursor_m)
        if changes & (Change.PROJECT | Change.SEGMENTS | Change.FORECAST | Change.CURSOR | Change.SKY):
            self.mini_donut.set_data(s.donut_data(labels=False))
            if s.samples is not None:
                self.info.update("\n".join(cursor_lines(s)))

    def action_zoom(self, factor: float) -> None:
        self.route_map.zoom(factor)

    def action_pan(self, dx: int, dy: int) -> None:
        self.route_map.pan(dx, dy)

    def action_fit_map(self) -> None:
        self.route_map.fit()

    def action_centre_map(self) -> None:
        self.route_map.centre_on_cursor()
