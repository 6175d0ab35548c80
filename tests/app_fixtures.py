"""Fixtures for the app tests: a small copy of the urban_canyon sample and Pilot helpers."""

from __future__ import annotations

import re
import shutil
import time
from pathlib import Path

import pytest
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


@pytest.fixture
def small_project(tmp_path) -> Path:
    return make_small_project(tmp_path / "canyon")


_FORECAST_CACHE: dict[str, Path] = {}


@pytest.fixture
def forecast_project(tmp_path_factory, tmp_path) -> Path:
    """A small project whose forecast is already in its cache (computed once per session)."""
    if "dir" not in _FORECAST_CACHE:
        from geoloc_studio.forecast import run_forecast
        from geoloc_studio.project import Project

        base = make_small_project(tmp_path_factory.mktemp("forecast") / "canyon")
        run_forecast(Project.load(base))
        _FORECAST_CACHE["dir"] = base
    dst = tmp_path / "canyon"
    shutil.copytree(_FORECAST_CACHE["dir"], dst)
    return dst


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
        await wait_until(pilot, lambda: app.findings is not None, what="the input checks")
    await pilot.pause()
