"""The studio's tabs, one module per pane; ``PANES`` is their order on screen.

How to add a pane (say ``qa.py``, the QA tab):

1. Write ``app/panes/qa.py`` with ``class QaPane(Pane)`` (from ``app.panes.base``; or ``CursorPane``
   from ``app.panes.cursor`` when the route cursor's arrow keys should work on it) and set
   ``TAB = "qa"``, ``KEY = "8"`` (the digit that shows it), ``LABEL = "QA"``, ``TITLE`` (the help's
   "Show ..." text) and ``ACTIONS`` (its keys as ``Action`` rows: they become its bindings, its help
   rows and its palette commands; the action methods are ``action_<name>`` on the pane).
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
5. Add the class to ``PANES`` below. The tab, its key, the help screen and the palette follow.

A key for an existing pane (e.g. "view in browser" on Segments and Jobs) is one ``Action`` row in
that pane's ``ACTIONS`` and one ``action_...`` method on it.
"""

from __future__ import annotations

from geoloc_studio.app.actions import APP_ACTIONS, GROUPS, Action
from geoloc_studio.app.panes.base import Pane
from geoloc_studio.app.panes.drives import DrivesPane
from geoloc_studio.app.panes.jobs import JobsPane
from geoloc_studio.app.panes.log import LogPane
from geoloc_studio.app.panes.overview import OverviewPane
from geoloc_studio.app.panes.qa import QaPane
from geoloc_studio.app.panes.route import RoutePane
from geoloc_studio.app.panes.segments import SegmentsPane
from geoloc_studio.app.panes.sky import SkyPane
from geoloc_studio.app.panes.time import TimePane

PANES: list[type[Pane]] = [OverviewPane, RoutePane, SkyPane, SegmentsPane, DrivesPane, JobsPane, LogPane, QaPane, TimePane]


def view_actions() -> list[Action]:
    """The digit keys that show each tab."""
    return [Action(p.KEY, f"show_tab('{p.TAB}')", f"Show {p.TITLE}", "Views") for p in PANES]


def all_actions() -> list[tuple[type[Pane] | None, Action]]:
    """Every key, with the pane that owns it (None: the app), in the help screen's order."""
    rows: list[tuple[type[Pane] | None, Action]] = [(None, a) for a in APP_ACTIONS + view_actions()]
    seen = {a for _, a in rows}
    for pane in PANES:
        for a in pane.actions():
            if a not in seen:
                seen.add(a)
                rows.append((pane, a))
    order = {g: i for i, g in enumerate(GROUPS)}
    return sorted(rows, key=lambda r: order.get(r[1].group, len(order)))
