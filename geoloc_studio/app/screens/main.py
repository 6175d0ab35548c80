"""The studio's one working screen: tabs for Overview, Route, Sky, Segments, Drives, Jobs and Log."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import Screen
from textual.widgets import Footer, Header, Static, TabbedContent, TabPane, Tabs

from geoloc_studio.app.widgets.chainage_strip import ChainageStrip
from geoloc_studio.app.widgets.drives_panel import DrivesPanel
from geoloc_studio.app.widgets.forecast_panel import ForecastPanel
from geoloc_studio.app.widgets.inputs_panel import InputsPanel
from geoloc_studio.app.widgets.jobs_panel import JobsPanel
from geoloc_studio.app.widgets.log_panel import LogPanel
from geoloc_studio.app.widgets.route_map import RouteMap
from geoloc_studio.app.widgets.segments_table import SegmentsTable
from geoloc_studio.app.widgets.settings_form import SettingsForm
from geoloc_studio.app.widgets.sky_donut import SkyDonut
from geoloc_studio.app.widgets.time_scrubber import TimeScrubber

MAP_LEGEND = (
    "[bold green]━[/] GNSS  [bold red]━[/] visual  [grey62]━[/] not forecast / unknown  "
    "[bold yellow]◯[/] cursor   buildings: brighter = taller   drive track: [#22d3ee]●[/] RTK [#c084fc]●[/] float "
    "[#fb923c]●[/] single [#fafafa]●[/] none   [dim]←/→ cursor  n/p segment  +/- zoom  h j k l pan  0 fit  d track[/]"
)
STRIP_LEGEND = (
    "usable satellites along the route: [#fb923c]━[/] worst epoch ([red]red[/] below the minimum)  "
    "[#38bdf8]━[/] mean  [yellow]┄[/] minimum for a fix  [on #5a1818] visual segment [/]  [white]│[/] cursor"
)
SKY_LEGEND = (
    "rim 0°, centre 90°, N up, E right   [on #6e5846] horizon mask [/]  [on #464646] no DSM [/]  "
    "solid: usable  [grey50]dotted[/]: blocked / below cut-off   ● usable now  [red]○[/] blocked now   "
    "time bar: [on #16823c] fix [/] [on #961e1e] no fix [/]   [dim], . time  G E R C J constellations  v export[/]"
)


class MainScreen(Screen):
    CSS_PATH = "main.tcss"

    def on_mount(self) -> None:
        # Left/right belong to the route cursor; tabs switch with 1-7 or a click.
        self.query_one(TabbedContent).query_one(Tabs).can_focus = False

    def compose(self) -> ComposeResult:
        yield Header()
        with TabbedContent(id="tabs", initial="overview"):
            with TabPane("Overview [1]", id="overview"):
                with Horizontal():
                    with VerticalScroll(id="overview-left"):
                        yield InputsPanel(id="inputs")
                        yield ForecastPanel(id="forecast")
                    yield SettingsForm(id="settings")
            with TabPane("Route [2]", id="route"):
                with Horizontal(id="route-top"):
                    with Vertical(id="route-map-box"):
                        yield RouteMap(id="map")
                        yield Static(MAP_LEGEND, id="map-legend", classes="legend")
                    with Vertical(id="route-side"):
                        yield SkyDonut(id="mini-donut")
                        yield Static("", id="route-info", classes="info")
                yield Static(STRIP_LEGEND, classes="legend")
                yield ChainageStrip(id="strip")
            with TabPane("Sky [3]", id="sky"):
                with Horizontal(id="sky-top"):
                    yield SkyDonut(id="donut")
                    with Vertical(id="sky-side"):
                        yield Static("", id="sky-info", classes="info")
                        yield Static("", id="sky-toggles", classes="info")
                yield Static(SKY_LEGEND, classes="legend")
                yield TimeScrubber(id="scrubber")
            with TabPane("Segments [4]", id="segments"):
                yield Static("", id="segments-help", classes="legend")
                yield SegmentsTable(id="table")
                yield Static(STRIP_LEGEND, classes="legend")
                yield ChainageStrip(id="segments-strip")
            with TabPane("Drives [5]", id="drives"):
                yield DrivesPanel(id="drives-panel")
            with TabPane("Jobs [6]", id="jobs"):
                yield JobsPanel(id="jobs-panel")
            with TabPane("Log [7]", id="log"):
                yield LogPanel(id="log-panel")
        yield Static("", id="status")
        yield Footer()
