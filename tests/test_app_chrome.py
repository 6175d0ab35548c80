"""The title bar, the tab bar and the footer (issue 15 item 8): one widget each instead of Textual's ``Header``
(four widgets) and ``Footer`` (one per key), showing and doing what those did."""

from __future__ import annotations

from textual.command import CommandPalette

from app_fixtures import open_and_wait, wait_until
from geoloc_studio.app.screens.main import StudioFooter, TabBar, TitleBar
from geoloc_studio.app.studio import GeolocApp


async def test_the_title_bar_shows_the_project_folder_and_its_icon_opens_the_palette(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(160, 50)) as pilot:
        await open_and_wait(pilot, checks=False)
        bar = app.screen.query_one(TitleBar)
        assert not bar.children  # one widget
        line = bar.render().plain
        assert line.startswith(" ⭘ ") and len(line) == 160
        # The app, the project and its folder.
        assert f"geoloc-studio — urban_canyon ({forecast_project})" in line
        assert line.index("geoloc-studio") > 8 and line.endswith(" " * 10)  # centred between icon and clock space

        await pilot.hover(TitleBar, offset=(2, 0))
        assert bar.tooltip == "Open the command palette"
        await pilot.hover(TitleBar, offset=(80, 0))
        assert bar.tooltip is None

        await pilot.click(TitleBar, offset=(2, 0))
        await wait_until(pilot, lambda: isinstance(app.screen, CommandPalette), what="the command palette")
        await pilot.press("escape")
        await wait_until(pilot, lambda: app.screen is app.main, what="the main screen")

        # A click on the title makes the bar three lines tall (the title in the middle), another one line.
        await pilot.click(TitleBar, offset=(80, 0))
        await pilot.pause()
        assert bar.size.height == 3 and bar.render().plain.split("\n")[1].strip().startswith("⭘ ")
        await pilot.click(TitleBar, offset=(80, 1))
        await pilot.pause()
        assert bar.size.height == 1


async def test_a_footer_key_clicked_does_what_its_key_does(forecast_project):
    from geoloc_studio.app.screens.help import HelpScreen

    app = GeolocApp(forecast_project)
    async with app.run_test(size=(80, 24)) as pilot:
        await open_and_wait(pilot, checks=False)
        footer = app.screen.query_one(StudioFooter)
        assert not footer.children  # one widget
        placed = {k.action: (x0, x1) for k, x0, x1 in footer.placed()}
        text = footer.render().plain
        assert text[slice(*placed["help"])] == " ? Help " and text[slice(*placed["command_palette"])] == "▏^p palette "

        await pilot.hover(StudioFooter, offset=(placed["command_palette"][0] + 2, 0))
        assert footer.tooltip == "Open the command palette"

        await pilot.click(StudioFooter, offset=(placed["help"][0] + 1, 0))
        await wait_until(pilot, lambda: isinstance(app.screen, HelpScreen), what="the help screen")
        await pilot.press("escape")
        await wait_until(pilot, lambda: app.screen is app.main, what="the main screen")

        # The Sky tab's keys after `3`, and a click on the palette key opens the palette.
        await pilot.press("3")
        await pilot.pause()
        own = {a.action for a in app.main.active_pane().actions() if a.footer}
        assert own <= {k.action for k, _, _ in footer.placed()}
        await pilot.click(StudioFooter, offset=(79, 0))
        await wait_until(pilot, lambda: isinstance(app.screen, CommandPalette), what="the command palette")


async def test_the_tab_bar_is_one_widget_and_a_label_clicked_shows_its_tab(forecast_project):
    from textual.widgets import Tab, Tabs

    from geoloc_studio.app.panes.sky import SkyPane
    from geoloc_studio.app.panes.time import TimePane

    app = GeolocApp(forecast_project)
    async with app.run_test(size=(160, 50)) as pilot:
        await open_and_wait(pilot, checks=False)
        bar = app.screen.query_one(TabBar)
        assert not bar.children and not app.screen.query(Tabs) and not app.screen.query(Tab)  # one widget
        placed = {tab: (label, x0, x1) for tab, label, x0, x1 in bar.placed()}
        labels, underline = bar.render().plain.split("\n")
        label, x0, x1 = placed["overview"]
        assert labels[x0:x1] == " Overview [1] " and set(underline[x0 + 1:x1 - 1]) == {"━"}

        # A click on a label (or on the underline below it) shows its tab, its pane made and focused.
        label, x0, x1 = placed["sky"]
        await pilot.click(TabBar, offset=(x0 + 2, 0))
        await wait_until(pilot, lambda: app.main.tabs.active == "sky", what="the Sky tab")
        await pilot.pause()
        sky = app.main.made("sky")
        assert isinstance(sky, SkyPane) and sky.display_shown and app.focused is sky.focus_target()
        assert bar.active == "sky" and app.main.made("overview").display_shown is False
        # The mark under the labels moved with it: under "Sky [3]" only.
        underline = bar.render().plain.split("\n")[1]
        assert underline[x0 + 1:x1 - 1] == "━" * len(label) and underline[x0] == "╸" and underline[x1 - 1] == "╺"

        _, x0, _ = placed["time"]
        await pilot.click(TabBar, offset=(x0 + 1, 1))
        await wait_until(pilot, lambda: app.main.tabs.active == "time", what="the Time tab")
        assert isinstance(app.main.made("time"), TimePane)
        # The digits still show a tab, and the bar follows.
        await pilot.press("1")
        await wait_until(pilot, lambda: bar.active == "overview", what="the Overview tab")
        assert app.main.tabs.active == "overview"


async def test_the_tab_switcher_announces_its_first_tab():
    # ContentSwitcher shows its first pane without its watcher: the first TabShown must name it.
    from textual.app import App
    from textual.widgets import Static, TabPane

    from geoloc_studio.app.messages import TabShown
    from geoloc_studio.app.screens.main import TabSwitcher

    shown: list[str] = []

    class Two(App):
        def compose(self):
            with TabSwitcher(initial="second"):
                yield TabPane("First", Static("1"), id="first")
                yield TabPane("Second", Static("2"), id="second")

        def on_tab_shown(self, message: TabShown) -> None:
            shown.append(message.tab)

    app = Two()
    async with app.run_test() as pilot:
        await pilot.pause()
        assert shown == ["second"]
        app.query_one(TabSwitcher).active = "first"
        await pilot.pause()
        assert shown == ["second", "first"]
