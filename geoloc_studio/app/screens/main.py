"""The studio's one working screen: a tab per pane (``app/panes``), the status line and the footer."""

from __future__ import annotations

from datetime import datetime
from typing import NamedTuple, TypeVar

from rich.style import Style as RichStyle
from rich.text import Text
from textual import events, on
from textual.app import ComposeResult
from textual.content import Content
from textual.message import Message
from textual.screen import Screen
from textual.style import Style
from textual.widget import AwaitMount, Widget
from textual.widgets import ContentSwitcher, Static, TabPane

from geoloc_studio.app.changes import Change
from geoloc_studio.app.messages import TabShown
from geoloc_studio.app.panes import TABS, Tab
from geoloc_studio.app.panes.base import Pane

P = TypeVar("P", bound=Pane)

TAB_PADDING = 2  # a Tab's padding (Textual's ``padding: 0 1``)


def tab_labels(panes: list[Tab] | list[type[Pane]], width: int, active: str) -> list[str]:
    """The tabs' labels in the first style whose row fits in ``width`` columns.

    ``Route [2]``, else ``2 Route``, else only the shown tab named (``1 2 3 Sky 4 ...``): a tab
    bar wider than the terminal scrolls, and the tabs off its edge (at 80 columns the Overview
    and the Time tab) could be neither read nor clicked.
    """
    styles = [
        [f"{p.LABEL} [{p.KEY}]" for p in panes],
        [f"{p.KEY} {p.LABEL}" for p in panes],
        [f"{p.KEY} {p.LABEL}" if active == p.TAB else p.KEY for p in panes],
    ]
    return next((labels for labels in styles if sum(len(t) + TAB_PADDING for t in labels) <= width), styles[-1])


def status_line(name: str, dirty: bool, cursor_m: float, selected: str | None, width: int | None) -> Content:
    """The status line in the first wording that fits ``width`` cells (None: the longest).

    At 80 columns the whole sentence ran past the edge and cut the selected segment's id; the
    shorter wordings keep every fact and shorten the words around them, then the project name.
    """
    wordings = (
        ("● unsaved changes (ctrl+s saves)", "   ", "cursor ", "selected "),
        ("● unsaved (ctrl+s)", "  ", "cursor ", "selected "),
        ("● unsaved (^s)", "  ", "", ""),
    )
    for unsaved, gap, cursor, sel in wordings:
        # Theme variables made for text on the status bar's background (yellow on a light bar was unreadable).
        mark = f"[b $text-warning]{unsaved}[/]" if dirty else "[$text-success]saved[/]"
        rest = Content.from_markup("  " + mark + gap + f"{cursor}$cursor m" + (f"{gap}{sel}$sel" if selected else ""),
                                   cursor=f"{cursor_m:.1f}", sel=selected or "")
        if width is None or rest.cell_length + len(name) <= width:
            return Content.from_markup("[b]$name[/b]", name=name) + rest
    # Even the shortest wording leaves too little room: the project's name gives way (the title has it).
    room = max(width - rest.cell_length - 1, 1)
    return Content.from_markup("[b]$name[/b]", name=name[:room] + "…") + rest


class StatusLine(Static):
    """The project, saved or not, the cursor and the selected segment, worded to fit its width."""

    _facts: tuple | None = None

    @property
    def facts(self) -> tuple | None:
        """What :meth:`show` was last given (None: a text is shown)."""
        return self._facts

    def show(self, name: str, dirty: bool, cursor_m: float, selected: str | None) -> None:
        self._facts = (name, dirty, cursor_m, selected)
        self.refresh()

    def show_text(self, text: str) -> None:
        self._facts = None
        self.update(text)

    def render(self):
        # Worded at each render: a resize re-renders it at the new width.
        if self._facts is None:
            return super().render()
        return status_line(*self._facts, self.content_size.width or None)


class TitleBar(Widget):
    """Textual's ``Header`` drawn by one widget: the icon (a click opens the command palette),
    the app's title and subtitle centred, a click elsewhere making it three lines tall.

    The ``Header`` is four widgets (icon, title, clock space, itself), each styled, laid out and
    drawn in the first frame (0.05 s of its CPU); this draws the same cells from one render.
    """

    DEFAULT_CSS = """
    TitleBar {
        dock: top;
        width: 100%;
        background: $panel;
        color: $foreground;
        height: 1;
    }
    TitleBar.-tall {
        height: 3;
    }
    """

    ICON = "⭘"
    ICON_CELLS = 8  # the Header's icon: width 8, padding 0 1
    CLOCK_CELLS = 10  # the Header's clock space (no clock), kept so the title stays where it was
    _hover_icon = False

    def on_mount(self) -> None:
        for name in ("title", "sub_title"):
            self.watch(self.app, name, self._title_changed, init=False)

    def _title_changed(self) -> None:
        self.refresh()

    def title_content(self) -> Content:
        """The title and subtitle as the app formats them (``title — subtitle``)."""
        return self.app.format_title(self.app.title, self.app.sub_title)

    def render(self) -> Content:
        width, height = self.content_size
        room = max(width - self.ICON_CELLS - self.CLOCK_CELLS, 0)
        title = self.title_content().truncate(room, ellipsis=True)
        left = (room - title.cell_length) // 2
        icon, blank = Content(f" {self.ICON}".ljust(self.ICON_CELLS)), Content.blank(self.ICON_CELLS)
        if self._hover_icon:
            # The Header's icon on hover (``background: $foreground 10%`` over the bar), all its rows.
            hover = Style(background=self.styles.background.blend(self.styles.color, 0.1))
            icon, blank = icon.stylize(hover), blank.stylize(hover)
        line = Content.assemble(icon, title.pad(left, room - left - title.cell_length), " " * self.CLOCK_CELLS)
        middle = (height - 1) // 2  # the Header's ``content-align: ... middle``
        return Content("\n").join(line if y == middle else blank for y in range(height))

    def _over_icon(self, x: int) -> bool:
        return 0 <= x < self.ICON_CELLS

    def on_mouse_move(self, event: events.MouseMove) -> None:
        self._show_hover(self._over_icon(event.x))

    def on_leave(self, event: events.Leave) -> None:
        self._show_hover(False)

    def _show_hover(self, over: bool) -> None:
        if over != self._hover_icon:
            self._hover_icon = over
            self.tooltip = "Open the command palette" if over else None
            self.refresh()

    async def on_click(self, event: events.Click) -> None:
        event.stop()
        if self._over_icon(event.x):
            await self.run_action("app.command_palette")
        else:
            self.toggle_class("-tall")


class StudioFooter(Widget, can_focus=False):
    """The screen's keys, drawn as Textual's ``Footer`` draws them (the tab's keys from the left,
    the palette key on the right), by one widget: the footer was a widget per key, each styled,
    laid out and drawn in the first frame. A key is clicked (a key press, a bell when greyed) and
    hovered as before. At 80 columns Textual's footer ran its last keys under the palette key
    (``f Fore▏``): where the keys do not fit, the project keys that the help lists anyway give way,
    in this order."""

    DEFAULT_CSS = """
    StudioFooter {
        dock: bottom;
        height: 1;
        width: 100%;
        color: $footer-foreground;
        background: $footer-background;
    }
    StudioFooter > .studio-footer--key {
        color: $footer-key-foreground;
        background: $footer-key-background;
        text-style: bold;
    }
    StudioFooter > .studio-footer--description {
        color: $footer-description-foreground;
        background: $footer-description-background;
    }
    StudioFooter > .studio-footer--hover {
        background: $block-hover-background;
    }
    StudioFooter > .studio-footer--edge {
        color: $foreground 20%;
    }
    """
    # Textual's FooterKey: the key bold in the key colour (padding 0 1), its description (padding
    # 0 1 0 0), greyed keys dim; the palette key docked right behind a ``vkey`` left edge, padding 1.
    COMPONENT_CLASSES = {"studio-footer--key", "studio-footer--description", "studio-footer--hover",
                         "studio-footer--edge"}
    GIVE_WAY = ("redo", "undo", "run_forecast")

    class Shown(NamedTuple):
        """One key as the footer shows it."""

        key: str
        action: str
        description: str
        key_display: str
        enabled: bool
        tip: str
        compact: bool = False  # the palette key's style: no padding, one space before the description

        @property
        def cells(self) -> int:
            if self.compact:
                return len(self.key_display) + (len(self.description) + 1 if self.description else 0)
            return len(self.key_display) + 2 + (len(self.description) + 1 if self.description else 0)

    _keys: tuple[Shown, ...] = ()  # the tab's keys, left to right
    _palette: Shown | None = None
    _hover: Shown | None = None

    def on_mount(self) -> None:
        # The screen's keys are known when it mounts: they are in the first frame (Textual's footer
        # composed none, then again once the screen signalled them, a second layout and redraw).
        self._read_keys()
        self.screen.bindings_updated_signal.subscribe(self, self.bindings_changed)

    def on_unmount(self) -> None:
        self.screen.bindings_updated_signal.unsubscribe(self)

    def bindings_changed(self, screen: Screen) -> None:
        # Only a redraw of this line, and only when what it shows changed (no new widgets, no layout).
        if screen is self.screen and self._read_keys():
            self.refresh()

    def _read_keys(self) -> bool:
        """Read the screen's keys; True if they changed."""
        shown: dict[str, StudioFooter.Shown] = {}
        palette = None
        for key, (_, b, enabled, tip) in self.screen.active_bindings.items():
            row = self.Shown(b.key, b.action, b.description, self.app.get_key_display(b), enabled, tip)
            if key == self.app.COMMAND_PALETTE_BINDING:
                palette = row._replace(tip=b.tooltip or b.description, compact=True)
            elif b.show:
                shown.setdefault(b.action, row)  # an action's first key only, as Textual's footer
        keys = tuple(shown.values())
        changed = (keys, palette) != (self._keys, self._palette)
        self._keys, self._palette = keys, palette
        return changed

    @property
    def keys(self) -> tuple[Shown, ...]:
        """The tab's keys the footer knows (shown or given way), left to right, without the palette key."""
        return self._keys

    def placed(self, width: int | None = None) -> list[tuple[Shown, int, int]]:
        """The keys shown at ``width`` (None: the footer's), each with its first and past-last cell;
        the palette key last."""
        width = self.size.width if width is None else width
        palette_cells = self._palette.cells + 2 if self._palette else 0  # its edge and padding
        keys = list(self._keys)
        for action in self.GIVE_WAY:
            if sum(k.cells for k in keys) + palette_cells <= width:
                break
            keys = [k for k in keys if k.action != action]
        out, x = [], 0
        for k in keys:
            out.append((k, x, x + k.cells))
            x += k.cells
        if self._palette:
            out.append((self._palette, width - palette_cells, width))
        return out

    def render(self) -> Text:
        width = self.size.width
        key_style = self.get_component_rich_style("studio-footer--key")
        description_style = self.get_component_rich_style("studio-footer--description")
        hover = RichStyle(bgcolor=self.get_component_rich_style("studio-footer--hover").bgcolor)
        line = Text(no_wrap=True, overflow="crop", end="")
        for k, x0, _ in self.placed(width):
            extra = (hover if k == self._hover else RichStyle()) + RichStyle(dim=not k.enabled)
            if k is self._palette:
                line = line[:x0]  # the palette key covers what ran under it
                line.pad_right(x0 - line.cell_len)
                line.append("▏", self.get_component_rich_style("studio-footer--edge") + extra)
            if k.compact:
                line.append(k.key_display, key_style + extra)
                line.append(f" {k.description}" if k.description else "", description_style + extra)
            else:
                line.append(f" {k.key_display} ", key_style + extra)
                line.append(f"{k.description} " if k.description else "", description_style + extra)
            if k is self._palette:
                line.append(" ", self.rich_style + extra)
        return line

    def _at(self, x: int) -> Shown | None:
        return next((k for k, x0, x1 in self.placed() if x0 <= x < x1), None)

    def on_mouse_move(self, event: events.MouseMove) -> None:
        key = self._at(event.x)
        if key != self._hover:
            self._hover = key
            self.tooltip = key.tip if key else None
            self.refresh()

    def on_leave(self, event: events.Leave) -> None:
        self._hover = None
        self.refresh()

    def on_mouse_down(self, event: events.MouseDown) -> None:
        key = self._at(event.x)
        if key is not None and key.enabled:
            self.app.simulate_key(key.key)
        elif key is not None:
            self.app.bell()


class TabSwitcher(ContentSwitcher):
    """The tabs' panes, one shown: ``active`` is the shown tab's id, as ``TabbedContent.active`` was."""

    def __init__(self, *children, initial: str | None = None, **kwargs):
        super().__init__(*children, initial=initial, **kwargs)
        self._first_tab = initial or ""

    @property
    def active(self) -> str:
        return self.current or ""

    @active.setter
    def active(self, tab: str) -> None:
        self.current = tab

    def get_pane(self, tab: str) -> TabPane:
        return self.get_child_by_id(tab, TabPane)

    def on_mount(self) -> None:
        # ContentSwitcher shows its first pane without its watcher (``current`` is still unset
        # here): say so, as the tab bar did.
        self.post_message(TabShown(self._first_tab))

    def watch_current(self, old: str | None, new: str | None) -> None:
        super().watch_current(old, new)
        if new:
            self.post_message(TabShown(new))


class TabBar(Widget, can_focus=False):
    """Textual's tab bar drawn by one widget: each tab's label (padding 1 each side, the shown
    one brighter), the underline below with the shown tab's label marked, a click on either row
    shows that tab. Textual's ``Tabs`` were a widget per tab, their row, its scroller and the
    underline, each styled, laid out and drawn in the first frame (0.11 s of its CPU with the
    ``TabbedContent``). Not focusable: left/right belong to the route cursor, the digits show a tab.
    """

    DEFAULT_CSS = """
    TabBar {
        width: 100%;
        height: 2;
        pointer: pointer;
    }
    TabBar > .tab-bar--tab {
        color: $foreground 50%;
    }
    TabBar > .tab-bar--active, TabBar > .tab-bar--hover {
        color: $foreground;
    }
    TabBar > .tab-bar--underline {
        color: $block-cursor-background;
        background: $foreground 10%;
    }
    TabBar:ansi > .tab-bar--tab {
        text-style: dim;
    }
    TabBar:ansi > .tab-bar--active {
        text-style: not dim bold;
    }
    TabBar:ansi > .tab-bar--underline {
        color: $block-cursor-background;
        background: $border-blurred;
    }
    """
    # Textual's Tab (``color: $foreground 50%``, active or hovered ``$foreground``, dim under ANSI)
    # and Underline (the bar ``━`` in ``$foreground 10%``, the shown tab's in the cursor colour).
    COMPONENT_CLASSES = {"tab-bar--tab", "tab-bar--active", "tab-bar--hover", "tab-bar--underline"}
    BAR, HALF_RIGHT, HALF_LEFT = "━", "╸", "╺"  # Textual's Bar

    _active = TABS[0].TAB
    _hover: str | None = None

    def show(self, tab: str) -> None:
        if tab != self._active:
            self._active = tab
            self.refresh()

    @property
    def active(self) -> str:
        return self._active

    def placed(self, width: int | None = None) -> list[tuple[str, str, int, int]]:
        """Each tab's id and label at ``width`` (None: the bar's), with its first and past-last cell."""
        width = self.size.width if width is None else width
        out, x = [], 0
        for row, label in zip(TABS, tab_labels(TABS, width, self._active), strict=True):
            out.append((row.TAB, label, x, x + len(label) + TAB_PADDING))
            x += len(label) + TAB_PADDING
        return out

    def render(self) -> Text:
        width = self.size.width
        styles = {name: self.get_component_rich_style(f"tab-bar--{name}") for name in ("tab", "active", "hover")}
        bar = self.get_component_rich_style("tab-bar--underline")
        labels = Text(no_wrap=True, overflow="crop", end="")
        start = end = 0
        for tab, label, x0, x1 in self.placed(width):
            name = "active" if tab == self._active else "hover" if tab == self._hover else "tab"
            labels.append(f" {label} ", styles["tab"] + styles[name])
            if tab == self._active:
                start, end = x0 + 1, x1 - 1  # the label's cells, not its padding
        labels.pad_right(width - labels.cell_len)
        labels.truncate(width)
        # Textual's Bar at whole cells: half a bar each side of the marked part.
        back, mark = RichStyle(color=bar.bgcolor), RichStyle(color=bar.color)
        end = min(end, width)
        line = Text(no_wrap=True, overflow="crop", end="")
        if start > 0:
            line.append(self.BAR * (start - 1) + self.HALF_RIGHT, back)
        line.append(self.BAR * (end - start), mark)
        if end < width:
            line.append(self.HALF_LEFT + self.BAR * (width - end - 1), back)
        return Text("\n", end="").join([labels, line])

    def _at(self, x: int) -> str | None:
        return next((tab for tab, _, x0, x1 in self.placed() if x0 <= x < x1), None)

    def on_click(self, event: events.Click) -> None:
        tab = self._at(event.x)
        if tab is not None:
            event.stop()
            self.post_message(self.Chosen(tab))

    def on_mouse_move(self, event: events.MouseMove) -> None:
        tab = self._at(event.x) if event.y == 0 else None
        if tab != self._hover:
            self._hover = tab
            self.refresh()

    def on_leave(self, event: events.Leave) -> None:
        if self._hover is not None:
            self._hover = None
            self.refresh()

    class Chosen(Message):
        """Tab ``tab``'s label was clicked."""

        def __init__(self, tab: str):
            super().__init__()
            self.tab = tab


class MainScreen(Screen):
    CSS_PATH = "main.tcss"
    # The shown tab puts the focus where its keys work (``GeolocApp._tab_activated``): Textual's
    # own first focus (the tab bar, which then refuses it) only made the footer compose once more.
    AUTO_FOCUS = ""

    def __init__(self) -> None:
        super().__init__()
        # The panes made so far, by tab: the first tab's now (mounted with the screen), each other
        # when its tab is first shown or the app asks for it (its module is imported then).
        self._panes: dict[str, Pane] = {}
        self._mounting: dict[str, AwaitMount] = {}
        self._unlogged: list[tuple] = []  # reported before the Log's pane was made
        self._make(TABS[0])
        self.tab_bar = TabBar()
        self.tabs = TabSwitcher(id="tabs", initial=TABS[0].TAB)
        self.status = StatusLine("", id="status")

    @property
    def panes(self) -> list[Pane]:
        """The panes made so far, in tab order."""
        return [self._panes[t.TAB] for t in TABS if t.TAB in self._panes]

    def pane(self, cls: type[P]) -> P:
        """The pane of class ``cls`` (made now if its tab was never shown)."""
        return self.pane_for_tab(cls.TAB)

    def pane_for_tab(self, tab: str) -> Pane | None:
        """The pane of tab ``tab`` (made now if it was never shown); None for no such tab."""
        if tab in self._panes:
            return self._panes[tab]
        row = next((t for t in TABS if tab == t.TAB), None)
        return self._make(row) if row is not None else None

    def made(self, tab: str) -> Pane | None:
        """The pane of tab ``tab`` if it has been made (nothing is imported or made here)."""
        return self._panes.get(tab)

    async def mounted_pane(self, tab: str) -> Pane | None:
        """:meth:`pane_for_tab`, once its widgets are mounted."""
        pane = self.pane_for_tab(tab)
        if tab in self._mounting:
            await self._mounting.pop(tab)
        return pane

    def active_pane(self) -> Pane | None:
        return self.pane_for_tab(self.tabs.active)

    def _make(self, tab: Tab) -> Pane:
        pane = tab.pane_class()()
        self._panes[tab.TAB] = pane
        if self.is_attached:
            if self.app.session.project is not None:
                pane.take_changes(Change.everything())  # all it has not seen
            self._mounting[tab.TAB] = self.tabs.get_pane(tab.TAB).mount(pane)
        if tab.TAB == "log":
            for entry in self._unlogged:
                pane.add(*entry)
            self._unlogged.clear()
        return pane

    def write_log(self, level: str, text: str, detail: str = "") -> None:
        """Write to the Log tab, or keep it for the Log's pane (made when first shown)."""
        pane = self.made("log")
        if pane is None:
            self._unlogged.append((level, text, detail, datetime.now()))
        else:
            pane.add(level, text, detail)

    async def build_hidden_panes(self) -> None:
        """Make and mount the other tabs' panes, one per frame, after the first screen is up."""
        for tab in TABS:
            if tab.TAB not in self._panes:
                await self.mounted_pane(tab.TAB)
                self.call_after_refresh(self.build_hidden_panes)
                return

    def watch_focused(self, focused) -> None:
        # Keys belong to the focused widget's pane: with nothing focused (a field was left, a
        # blank spot clicked) the tab's keys would be dead, so its key widget takes the focus back.
        if focused is None:
            self.call_after_refresh(self._refocus)

    def _refocus(self) -> None:
        pane = self.active_pane()
        target = pane.focus_target() if pane is not None else None
        if self.focused is None and target is not None and self.is_attached:
            target.focus()

    @on(TabShown)
    def _tab_shown(self, event: TabShown) -> None:
        self.tab_bar.show(event.tab)

    @on(TabBar.Chosen)
    def _tab_chosen(self, event: TabBar.Chosen) -> None:
        self.tabs.active = event.tab

    @on(TabPane.Focused)
    def _pane_focused(self, event: TabPane.Focused) -> None:
        # A widget of a hidden tab was focused (by the app): show its tab, as TabbedContent did.
        if event.tab_pane.id:
            self.tabs.active = event.tab_pane.id

    def compose(self) -> ComposeResult:
        yield TitleBar()
        yield self.tab_bar
        with self.tabs:
            for tab in TABS:
                with TabPane(f"{tab.LABEL} [{tab.KEY}]", id=tab.TAB):
                    if tab.TAB in self._panes:
                        yield self._panes[tab.TAB]
        yield self.status
        yield StudioFooter()
