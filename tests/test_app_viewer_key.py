"""The Segments tab's "inspect in 3D" key: the viewer starts in a worker, its URL is logged, and a
second press reuses the running server (flown to the new segment)."""

from __future__ import annotations

import sys
import urllib.request

from app_fixtures import open_and_wait, wait_until
from geoloc_studio.app.studio import GeolocApp
from viewer_fixtures import write_project


def _log(app) -> list[str]:
    return [text for _level, text in app.log_pane.log_panel.entries]


async def test_inspect_key_starts_then_reuses_the_viewer(tmp_path):
    root = write_project(tmp_path / "street", n_points=3000)
    app = GeolocApp(root)
    async with app.run_test(size=(160, 50)) as pilot:
        await open_and_wait(pilot, checks=False)
        assert app.viewer_service is None  # nothing of the viewer before the key
        await pilot.press("4")
        app.session.selected_id = "seg-a"
        await pilot.press("i")
        await wait_until(pilot, lambda: app.viewer_service is not None and app.viewer_service.viewer is not None
                         and not any(w.name == "viewer" and w.is_running for w in app.workers), 300, "the viewer")
        viewer = app.viewer_service.viewer
        url = viewer.url
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=10) as r:
            assert r.status == 200
        assert viewer.scene.point_count == 3000 and viewer.state.focus == "seg-a"
        assert any(url in line and "seg-a" in line and "a new viewer" in line for line in _log(app))

        app.session.selected_id = "seg-b"
        await pilot.press("i")
        await wait_until(pilot, lambda: viewer.state.focus == "seg-b"
                         and not any(w.name == "viewer" and w.is_running for w in app.workers), 120, "the fly-to")
        assert app.viewer_service.viewer is viewer  # the same server
        assert any(url in line and "seg-b" in line and "the running viewer" in line for line in _log(app))
    assert app.viewer_service.viewer is None  # stopped with the app


def test_the_app_does_not_import_viser_or_playwright_at_start_up():
    import subprocess

    code = ("import sys; import geoloc_studio.app.studio, geoloc_studio.app.panes; "
            "print(sorted(m for m in ('viser', 'playwright') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
