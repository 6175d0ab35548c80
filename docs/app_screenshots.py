"""Regenerate the app screenshots in docs/img/ from the urban_canyon sample.

    /work/venv/bin/python docs/app_screenshots.py

Runs the forecast first when the sample has no cached one (about a minute on two cores).
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_projects" / "urban_canyon"
OUT = ROOT / "docs" / "img"
SIZE = (160, 50)


async def shoot() -> None:
    from geoloc_studio.app.studio import GeolocApp

    app = GeolocApp(SAMPLE)
    async with app.run_test(size=SIZE) as pilot:
        while not app.ready.is_set() or app.findings is None:
            await pilot.pause(0.05)
        if app.data.forecast is None:
            await pilot.press("f")
            while app.data.forecast is None:
                await pilot.pause(0.2)
        f = app.data.forecast
        # In the deepest canyon, at 08:00 UTC: the picture the docs explain.
        app.cursor = int(np.argmin(np.abs(f.chainage_m - 1000.0)))
        app.epoch = int(np.argmin(np.abs(f.times_utc - np.datetime64("2022-02-04T08:00"))))
        app._cursor_changed()
        for tab, name in (("overview", "app-overview"), ("route", "app-route"), ("sky", "app-sky"), ("segments", "app-segments")):
            app.action_show_tab(tab)
            await pilot.pause(0.3)
            app.clear_notifications()
            await pilot.pause()
            app.save_screenshot(str(OUT / f"{name}.svg"))
            print(f"wrote {OUT / name}.svg")


if __name__ == "__main__":
    asyncio.run(shoot())
