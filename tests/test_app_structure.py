"""The app's shape: a session without Textual, panes that own their keys, one worker-outcome path."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from geoloc_studio.app.actions import APP_ACTIONS
from geoloc_studio.app.panes import PANES, all_actions
from geoloc_studio.app.studio import GeolocApp

ROOT = Path(__file__).resolve().parent.parent


def test_the_session_imports_no_textual():
    code = "import sys, geoloc_studio.app.session; print(sorted(m for m in sys.modules if m.split('.')[0] == 'textual'))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


def _method(owner, action: str):
    return getattr(owner, f"action_{action.split('(')[0]}", None)


def test_every_key_has_its_action_on_its_owner_and_tabs_are_distinct():
    assert len({p.TAB for p in PANES}) == len({p.KEY for p in PANES}) == len(PANES)
    for owner, a in all_actions():
        assert _method(owner or GeolocApp, a.action) is not None, (owner, a.action)
    keys = [k for a in APP_ACTIONS for k in a.keys.split(",")]
    assert len(keys) == len(set(keys))


@pytest.mark.parametrize("pane", PANES, ids=lambda p: p.__name__)
def test_a_pane_binds_only_its_own_and_inherited_keys(pane):
    bound = {b.key for b in pane._merged_bindings.key_to_bindings.values() for b in b}
    declared = {k for a in pane.actions() for k in a.keys.split(",")}
    assert bound == declared


async def test_a_failing_worker_is_logged_once_and_the_app_carries_on(tmp_path):
    from app_fixtures import wait_until

    app = GeolocApp(tmp_path / "nowhere")
    async with app.run_test(size=(100, 30)) as pilot:
        # The main screen (and its Log) replaces the first one once the open worker is done.
        await wait_until(pilot, lambda: app.main is not None, what="the main screen")
        log = app.log_pane.log_panel
        await wait_until(pilot, lambda: any(level == "error" for level, _ in log.entries), what="the error")
        # The title is set after the error is logged (call_next): once it is, the failure was handled.
        await wait_until(pilot, lambda: app.sub_title == "no project", what="the title")
        errors = [t for level, t in log.entries if level == "error"]
        assert len(errors) == 1 and errors[0].startswith("opening the project failed: ")
        assert str(tmp_path / "nowhere") in errors[0]
        assert app.is_running and app.sub_title == "no project"
