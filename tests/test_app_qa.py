"""The QA tab, driven with Pilot: the same table and verdicts as `geoloc-studio qa`, and the key
that opens the HTML report."""

from __future__ import annotations

import shutil

import tomlkit

from app_fixtures import SAMPLE, open_and_wait, wait_until
from geoloc_studio.app.panes.qa import QaPane
from geoloc_studio.app.studio import GeolocApp
from geoloc_studio.qa import build_report
from geoloc_studio.qa.text import summary_row

SIZE = (160, 50)


def _with_clip(folder) -> None:
    (folder / "drives").mkdir(exist_ok=True)
    shutil.copy(SAMPLE / "drives" / "clip_foxglove.mcap", folder / "drives" / "clip_foxglove.mcap")
    doc = tomlkit.parse((folder / "project.toml").read_text())
    drives = tomlkit.aot()
    t = tomlkit.table()
    t["name"], t["path"] = "clip_foxglove", "drives/clip_foxglove.mcap"
    drives.append(t)
    doc["inputs"]["drives"] = drives
    (folder / "project.toml").write_text(tomlkit.dumps(doc))


async def test_qa_tab_shows_the_report_and_opens_it(forecast_project, monkeypatch):
    _with_clip(forecast_project)
    opened: list[str] = []
    # the one thing a test machine cannot do is show a browser: record what would be opened
    monkeypatch.setattr("webbrowser.open", lambda uri, *a, **k: opened.append(uri) or True)
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        pane = app.main.query_one(QaPane)
        await pilot.press(QaPane.KEY)
        assert "press r to run" in str(pane.status.render())
        await pilot.press("r")
        await wait_until(pilot, lambda: pane.report_obj is not None, what="the QA run")
        expected = build_report(forecast_project)
        table = pane.table
        rows = [[str(c) for c in table.get_row_at(i)] for i in range(table.row_count)]
        assert rows == [summary_row(s) for s in expected.segments] and len(rows) >= 1
        assert all(r[-1] == "needs work" for r in rows)  # no map packs in this project
        assert "project verdict: needs work" in str(pane.status.render())
        details = str(pane.details.render())
        assert "no map pack at maps/" in details and "forecast vs drive clip_foxglove" in details
        html = forecast_project / "qa" / "report.html"
        assert html.is_file() and (forecast_project / "qa" / "report.json").is_file()
        await pilot.press("o")
        await pilot.pause()
        assert opened == [html.resolve().as_uri()]
