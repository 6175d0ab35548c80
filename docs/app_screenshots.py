"""Regenerate the app screenshots in docs/img/ from the urban_canyon sample.

    /work/venv/bin/python docs/app_screenshots.py

Runs the forecast first when the sample has no cached one (about a minute on two cores). The
Drives pictures show the sample's drives as they are on disk (the big ones are generated on
demand). The Jobs pictures come from a real map build of the small generated street of the
mapping tests (tests/mapping_fixtures.py, about a minute), in a temporary folder.
"""

from __future__ import annotations

import asyncio
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_projects" / "urban_canyon"
OUT = ROOT / "docs" / "img"
SIZE = (160, 50)


async def shoot(project: Path) -> None:
    from geoloc_studio.app.session import Change
    from geoloc_studio.app.studio import GeolocApp

    app = GeolocApp(project)
    async with app.run_test(size=SIZE) as pilot:
        while not app.ready.is_set() or app.session.findings is None:
            await pilot.pause(0.05)
        if app.session.forecast is None:
            await pilot.press("f")
            while app.session.forecast is None:
                await pilot.pause(0.2)
        f = app.session.forecast
        # In the deepest canyon, at 08:00 UTC: the picture the docs explain.
        app.session.set_epoch(int(np.argmin(np.abs(f.times_utc - np.datetime64("2022-02-04T08:00")))))
        app.move_cursor(int(np.argmin(np.abs(f.chainage_m - 1000.0))))
        for tab, name in (("overview", "app-overview"), ("route", "app-route"), ("sky", "app-sky"), ("segments", "app-segments")):
            app.action_show_tab(tab)
            await pilot.pause(0.3)
            app.clear_notifications()
            await pilot.pause()
            app.save_screenshot(str(OUT / f"{name}.svg"))
            print(f"wrote {OUT / name}.svg")
        while app.session.drives is None:
            await pilot.pause(0.2)
        app.action_show_tab("drives")
        await pilot.pause(0.3)
        app.clear_notifications()
        await pilot.pause()
        app.save_screenshot(str(OUT / "app-drives.svg"))
        print(f"wrote {OUT / 'app-drives.svg'}")
        # The mapping drive's track where it leaves open sky for the first canyon.
        s = app.session
        s.drive_selected = next((d.name for d in s.drives if d.name == "mapping" and d.info), s.drive_selected)
        app.move_cursor(int(np.argmin(np.abs(f.chainage_m - 870.0))))
        app.action_show_tab("route")
        app.refresh_panes(Change.DRIVES)
        await pilot.press("plus", "plus", "c")
        await pilot.pause(0.3)
        app.clear_notifications()
        await pilot.pause()
        app.save_screenshot(str(OUT / "app-route-track.svg"))
        print(f"wrote {OUT / 'app-route-track.svg'}")


async def shoot_time(project: Path) -> None:
    """The Time tab at 160x50 and 80x24 (in seg-001 at 1000 m, 08:00 UTC), its export, and the Log searched."""
    import shutil

    from geoloc_studio.app.studio import GeolocApp

    for size, name in ((SIZE, "app-time"), ((80, 24), "app-time-80x24")):
        app = GeolocApp(project)
        async with app.run_test(size=size) as pilot:
            while not app.ready.is_set() or app.session.findings is None:
                await pilot.pause(0.05)
            f = app.session.forecast
            app.session.set_epoch(int(np.argmin(np.abs(f.times_utc - np.datetime64("2022-02-04T08:00")))))
            app.move_cursor(int(np.argmin(np.abs(f.chainage_m - 1000.0))))
            await pilot.press("9")
            await pilot.pause(0.3)
            app.clear_notifications()
            await pilot.pause()
            app.save_screenshot(str(OUT / f"{name}.svg"))
            print(f"wrote {OUT / name}.svg")
            if size == SIZE:
                await pilot.press("v")
                await pilot.pause(0.5)
                for suffix in (".svg", ".png"):
                    src = project / "exports" / f"time_001000m_seg-001{suffix}"
                    shutil.copyfile(src, OUT / f"time-export{suffix}")
                    print(f"wrote {OUT / 'time-export'}{suffix} (from {src})")
                await pilot.press("7", "slash", *"element", "enter")
                await pilot.pause(0.3)
                app.clear_notifications()
                await pilot.pause()
                app.save_screenshot(str(OUT / "app-log.svg"))
                print(f"wrote {OUT / 'app-log.svg'}")


async def shoot_jobs(folder: Path) -> None:
    from geoloc_studio.app.studio import GeolocApp
    from geoloc_studio.mapping.build import BuildConfig
    from geoloc_studio.mapping.keyframes import KeyframeConfig

    sys.path.insert(0, str(ROOT / "tests"))
    from mapping_fixtures import Street, write_project

    write_project(folder, Street(length_m=60))
    app = GeolocApp(folder, build_config=BuildConfig(keyframes=KeyframeConfig(spacing_m=1.0)))
    async with app.run_test(size=SIZE) as pilot:
        while not app.ready.is_set() or app.session.drives is None:
            await pilot.pause(0.05)
        await pilot.press("4", "b", "enter")
        while not any(j.status == "running" and "sfm" in j.message for j in app.session.jobs.values()):
            await pilot.pause(0.2)
        await pilot.pause(3.0)
        app.clear_notifications()
        await pilot.pause()
        app.save_screenshot(str(OUT / "app-jobs-running.svg"))
        print(f"wrote {OUT / 'app-jobs-running.svg'}")
        while not any(j.status in ("done", "failed") for j in app.session.jobs.values()):
            await pilot.pause(0.5)
        await pilot.pause(0.5)
        app.clear_notifications()
        await pilot.pause()
        app.save_screenshot(str(OUT / "app-jobs.svg"))
        print(f"wrote {OUT / 'app-jobs.svg'}")


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--project", type=Path, default=SAMPLE, help="a copy of the sample (with a cached forecast)")
    parser.add_argument("--no-jobs", action="store_true", help="skip the Jobs pictures (a real map build)")
    parser.add_argument("--only-time", action="store_true", help="only the Time tab, its export and the Log")
    args = parser.parse_args()
    asyncio.run(shoot_time(args.project))
    if args.only_time:
        sys.exit(0)
    asyncio.run(shoot(args.project))
    if not args.no_jobs:
        with tempfile.TemporaryDirectory() as tmp:
            asyncio.run(shoot_jobs(Path(tmp) / "street"))
