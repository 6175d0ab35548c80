"""The studio's tabs, one module per pane; ``TABS`` is their order on screen.

``TABS`` names each tab without importing its pane's module: the main screen draws the tab bar
and binds the digits from it, and a pane's module is imported, and the pane made, when its tab
is first shown (or the app asks for the pane). ``PANES`` (every pane class, in tab order) imports
them all: for the help screen, the palette and the tests.

How to add a pane (say ``qa.py``, the QA tab):

1. Write ``app/panes/qa.py`` with ``class QaPane(Pane)`` (from ``app.panes.base``; or ``CursorPane``
   from ``app.panes.cursor`` when the route cursor's arrow keys should work on it) with its
   ``ACTIONS`` (its keys as ``Action`` rows: they become its bindings, its help rows and its
   palette commands; the action methods are ``action_<name>`` on the pane), and add its row to
   ``TABS`` below: ``Tab("qa", "8", "QA", "QA (report and verdicts)", "qa:QaPane")`` (the tab's
   id, the digit that shows it, its label, the help's "Show ..." text, where the class is); the
   class gets them as ``TAB``, ``KEY``, ``LABEL`` and ``TITLE``.
2. Build its widgets in ``__init__`` as typed attributes (``self.table = QaTable(id="qa-table")``),
   yield them in ``compose`` and return the one that takes the keys from ``focus_target``. Put
   its CSS in ``qa.tcss`` beside the module: it is loaded (scoped to the pane) without a line of code.
3. Redraw in ``show_changes(changes)``: read ``self.session`` (``app/session.py``: the project,
   segments, cursor, drives, jobs), test the ``Change`` flags you depend on. After changing the
   session yourself, call ``self.changed(flags, "what the log should say")``: the app then hands
   the flags to every pane. Ask the app for things with a message from ``app/messages.py`` (e.g.
   ``CursorMoved``, ``BuildRequested``); add a new one there when no message fits.
   ``show_changes`` runs only while the pane's tab is shown: what changed while it was hidden is
   handed over (all flags together) when it is shown again. Its widgets are mounted when the tab
   is first shown, or one tab per frame after the first screen (the Log keeps what is reported
   before and writes it when it mounts).
4. Long work runs in a worker: ``@work(thread=True, name="qa_run", exit_on_error=False)`` that
   returns its result or raises; ``qa_run_done(self, result)`` gets the result, errors are logged
   for you (``WORKER_LABELS = {"qa_run": "QA run failed"}`` names them), and ``qa_run_failed(self,
   text, cancelled)`` can reset a progress line. Wrap an action's risky body in
   ``with reported(self, "qa"):`` (``app/workers.py``) instead of a try/except.
5. The tab, its key, the help screen and the palette follow from its row in ``TABS``.

A key for an existing pane (e.g. "view in browser" on Segments and Jobs) is one ``Action`` row in
that pane's ``ACTIONS`` and one ``action_...`` method on it.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

from geoloc_studio.app.actions import APP_ACTIONS, GROUPS, Action

if TYPE_CHECKING:
    from geoloc_studio.app.panes.base import Pane


@dataclass(frozen=True)
class Tab:
    """One tab, named without importing its pane (the attribute names are the pane class's)."""

    TAB: str  # the tab's id
    KEY: str  # the digit that shows it
    LABEL: str  # its label (the key is added)
    TITLE: str  # "Show <TITLE>" in the help and the palette
    where: str  # "module:Class" of its pane under geoloc_studio.app.panes

    def pane_class(self) -> type[Pane]:
        module, name = self.where.split(":")
        return getattr(importlib.import_module(f"{__name__}.{module}"), name)


TABS: list[Tab] = [
    Tab("overview", "1", "Overview", "Overview (inputs, settings, forecast)", "overview:OverviewPane"),
    Tab("route", "2", "Route", "Route map", "route:RoutePane"),
    Tab("sky", "3", "Sky", "Sky view", "sky:SkyPane"),
    Tab("segments", "4", "Segments", "Segments table", "segments:SegmentsPane"),
    Tab("drives", "5", "Drives", "Drives", "drives:DrivesPane"),
    Tab("jobs", "6", "Jobs", "Jobs (map builds)", "jobs:JobsPane"),
    Tab("log", "7", "Log", "Log", "log:LogPane"),
    Tab("qa", "8", "QA", "QA (report and verdicts)", "qa:QaPane"),
    Tab("time", "9", "Time", "Time of day", "time:TimePane"),
]


def tab_of(module: str, name: str) -> Tab | None:
    """The tab whose pane is class ``name`` of module ``module`` (None: not a tab's pane)."""
    where = f"{module.removeprefix(__name__ + '.')}:{name}"
    return next((t for t in TABS if t.where == where), None)


def pane_classes() -> list[type[Pane]]:
    """Every pane class, in tab order (imports every pane's module)."""
    return [t.pane_class() for t in TABS]


def __getattr__(name: str):
    if name == "PANES":
        return pane_classes()
    raise AttributeError(name)


def view_actions() -> list[Action]:
    """The digit keys that show each tab."""
    return [Action(t.KEY, f"show_tab('{t.TAB}')", f"Show {t.TITLE}", "Views") for t in TABS]


def all_actions() -> list[tuple[type[Pane] | None, Action]]:
    """Every key, with the pane that owns it (None: the app), in the help screen's order."""
    rows: list[tuple[type[Pane] | None, Action]] = [(None, a) for a in APP_ACTIONS + view_actions()]
    seen = {a for _, a in rows}
    for pane in pane_classes():
        for a in pane.actions():
            if a not in seen:
                seen.add(a)
                rows.append((pane, a))
    order = {g: i for i, g in enumerate(GROUPS)}
    return sorted(rows, key=lambda r: order.get(r[1].group, len(order)))
