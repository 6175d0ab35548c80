"""Helpers for the app tests: a small copy of the urban_canyon sample and Pilot helpers (the
fixtures built on them are in conftest.py)."""

from __future__ import annotations

import re
import shutil
import time
from pathlib import Path

import tomlkit

SAMPLE = Path(__file__).resolve().parent.parent / "sample_projects" / "urban_canyon"


def make_small_project(folder: Path) -> Path:
    """The sample project's forecast inputs with coarse settings: 25 m samples, 13 epochs over 6 h.

    The forecast then takes about two seconds instead of a minute; the DSM, route and
    element sets are the sample's own.
    """
    # The forecast's inputs only: no cache, exports, drives (their panel is another issue's) or footprints.
    shutil.copytree(
        SAMPLE, folder, ignore=shutil.ignore_patterns("cache", "exports", "drives", "*.bak", "buildings.geojson")
    )
    doc = tomlkit.parse((SAMPLE / "project.toml").read_text())
    doc["inputs"].pop("drives", None)
    doc.pop("map_builds", None)
    doc.pop("segments", None)  # the forecast proposes them
    text = tomlkit.dumps(doc)
    for key, value in (("sample_spacing_m", "25.0"), ("step_s", "1800"), ("end_utc", "2022-02-04T12:00:00Z")):
        text, n = re.subn(rf"(?m)^{key} = [^#\n]*", f"{key} = {value} ", text)
        assert n == 1, key
    (folder / "project.toml").write_text(text)
    return folder


async def wait_until(pilot, predicate, timeout_s: float = 60.0, what: str = "condition") -> None:
    """Let the app run until ``predicate()`` holds (workers finish in their own threads)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        await pilot.pause(0.05)
    await pilot.pause()


async def open_and_wait(pilot, checks: bool = True) -> None:
    app = pilot.app
    await wait_until(pilot, app.ready.is_set, what="the project to load")
    if checks:
        await wait_until(pilot, lambda: app.session.findings is not None, what="the input checks")
    await pilot.pause()


STREET_ORIGIN_M = (530000.0, 180000.0)  # British National Grid


def write_poor_gnss_project(root: Path) -> Path:
    """A 200 m straight route with one visual segment and one real MCAP drive along it whose GNSS
    never gets better than a 4 m single fix: a map build of it fails at once, with a clear error.

    No DSM or element sets (the app reports them missing and carries on).
    """
    import json

    import cv2
    import numpy as np
    from pyproj import Transformer

    from geoloc_studio.drives.write import DriveWriter

    x0, y0 = STREET_ORIGIN_M
    (root / "drives").mkdir(parents=True, exist_ok=True)
    (root / "route.geojson").write_text(json.dumps({
        "type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::27700"}},
        "features": [{"type": "Feature", "properties": {},
                      "geometry": {"type": "LineString", "coordinates": [[x0, y0], [x0 + 200.0, y0]]}}]}))
    (root / "project.toml").write_text('''schema_version = 1
name = "poor_gnss"
crs = "EPSG:27700"

[inputs]
dsm = ["dsm.tif"]
elements = ["tle.txt"]

[inputs.route]
path = "route.geojson"

[[inputs.drives]]
name = "poor"
path = "drives/poor.mcap"

[forecast]
margin_m = 10.0

[[segments]]
id = "seg-001"
start_m = 80.0
end_m = 120.0
mode = "visual"
''')
    to_wgs = Transformer.from_crs("EPSG:27700", "EPSG:4326", always_xy=True)
    rng = np.random.default_rng(3)
    k = np.array([[60.0, 0, 32.0], [0, 60.0, 24.0], [0, 0, 1]])
    with DriveWriter(root / "drives" / "poor.mcap") as w:
        w.camera_info(1_000_000_000_000, k, 64, 48)
        for i, along in enumerate(np.arange(50.0, 150.0, 2.0)):
            t_ns = 1_000_000_000_000 + i * 200_000_000
            _ok, jpg = cv2.imencode(".jpg", rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
            w.compressed_image(t_ns, jpg.tobytes())
            lon, lat = to_wgs.transform(x0 + along + rng.normal(0, 3), y0 + rng.normal(0, 3))
            w.navsat_fix(t_ns, lat, lon, 55.0, 0, [16.0, 0, 0, 0, 16.0, 0, 0, 0, 64.0])
    return root
