"""The studio's one working screen: a tab per pane (``app/panes``), the status line and the footer."""

from __future__ import annotations

from datetime import datetime
from typing import NamedTuple, TypeVar

from textual import events, on
from textual.app import ComposeResult
from textual.content import Content
from textual.screen import Screen
from textual.widget import AwaitMount
from textual.widgets import Footer, Header, Static, TabbedContent, TabPane, Tabs
from textual.widgets._footer import FooterKey

from geoloc_studio.app.changes import Change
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


class StudioFooter(Footer):
    """Textual's footer, which at 80 columns ran its last keys under the palette key (``f Fore▏``):
    where the keys do not fit, the project keys that the help lists anyway give way, in this order."""

    GIVE_WAY = ("redo", "undo", "run_forecast")

    class Shown(NamedTuple):
        """One key as the footer shows it."""

        key: str
        action: str
        description: str
        show: bool
        enabled: bool
        tip: str

        def layout(self) -> tuple:
            """All but ``enabled``: what takes new widgets when it changes."""
            return self._replace(enabled=True)

    _composed: tuple[Shown, ...] = ()  # the keys as last composed
    _queued = False

    def compose(self) -> ComposeResult:
        # Textual's footer composes no keys until the screen signals its bindings, then again
        # with them (a second layout and redraw of the whole first frame, 0.06 s): the screen's
        # keys are known when it mounts, so they are composed with it.
        self.set_reactive(Footer._bindings_ready, True)
        self._composed = self._keys()
        yield from super().compose()

    def _keys(self) -> tuple[Shown, ...]:
        if not self._bindings_ready:
            return ()
        return tuple(self.Shown(b.key, b.action, b.description, b.show, enabled, tip)
                     for _, b, enabled, tip in self.screen.active_bindings.values())

    def bindings_changed(self, screen: Screen) -> None:
        # Textual's footer recomposes at every bindings update, three times at start as the screen's
        # focus and keys settle (each a layout and a redraw): here only when the keys it shows change.
        self._bindings_ready = True
        if self._queued or not screen.app.app_focus or not self.is_attached or screen is not self.screen:
            return
        self._queued = True
        self.call_after_refresh(self._recompose_if_changed)

    async def _recompose_if_changed(self) -> None:
        self._queued = False
        keys = self._keys()
        if not self.is_attached or keys == self._composed:
            return
        if [k.layout() for k in keys] == [k.layout() for k in self._composed]:
            # Only keys came alive or went grey (the project has opened): no new widgets needed.
            enabled = {(k.key, k.action): k.enabled for k in keys}
            for key in self.query(FooterKey):
                # What FooterKey's constructor does with its ``disabled`` (not the widget's own state).
                key._disabled = not enabled.get((key.key, key.action), not key._disabled)
                key.set_class(key._disabled, "-disabled")
            self._composed = keys
            return
        await self.recompose()

    async def recompose(self) -> None:
        await super().recompose()
        self._fit(self.size.width)

    def on_resize(self, event: events.Resize) -> None:
        self._fit(event.size.width)

    def _fit(self, width: int) -> None:
        keys = list(self.query(FooterKey))
        if not width or not keys:
            return
        # A key's cells: its padding (one each side of the key, one after the description) and
        # text; the palette key adds its left border.
        cells = {k: len(k.key_display) + len(k.description) + 3 + k.has_class("-command-palette") for k in keys}
        shown = set(keys)
        for action in self.GIVE_WAY:
            if sum(cells[k] for k in shown) <= width:
                break
            shown -= {k for k in keys if k.action == action}
        for k in keys:
            if k.display != (k in shown):  # (setting it, even unchanged, costs the screen a layout)
                k.display = k in shown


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
        self.tabs = TabbedContent(id="tabs", initial=TABS[0].TAB)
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

    def on_mount(self) -> None:
        # Left/right belong to the route cursor; tabs switch with their digit or a click.
        self.tabs.query_one(Tabs).can_focus = False

    def on_resize(self, event: events.Resize) -> None:
        self._label_tabs(event.size.width)

    @on(TabbedContent.TabActivated)
    def _tab_shown(self, event: TabbedContent.TabActivated) -> None:
        self._label_tabs(self.size.width)

    def _label_tabs(self, width: int) -> None:
        labels = tab_labels(TABS, width, self.tabs.active)
        for row, label in zip(TABS, labels, strict=True):
            tab = self.tabs.get_tab(row.TAB)
            if tab.label_text != label:
                tab.label = label

    def compose(self) -> ComposeResult:
        yield Header()
        with self.tabs:
            for tab in TABS:
                with TabPane(f"{tab.LABEL} [{tab.KEY}]", id=tab.TAB):
                    if tab.TAB in self._panes:
                        yield self._panes[tab.TAB]
        yield self.status
        yield StudioFooter()
