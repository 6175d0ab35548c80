"""Fixtures shared by the test modules (pytest finds them here; helpers stay in *_fixtures.py)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from app_fixtures import make_small_project


@pytest.fixture(autouse=True)
def user_config_home(tmp_path_factory, monkeypatch) -> Path:
    """The app's user config (recent projects, theme) goes to a folder of the test's, never ~/.config."""
    home = tmp_path_factory.mktemp("xdg_config")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(home))
    return home


@pytest.fixture
def small_project(tmp_path) -> Path:
    return make_small_project(tmp_path / "canyon")


@pytest.fixture(scope="session")
def forecasted_base(tmp_path_factory) -> Path:
    """A small project with its forecast in its cache, computed once per session; copy it before use."""
    from geoloc_studio.forecast import run_forecast
    from geoloc_studio.project import Project

    base = make_small_project(tmp_path_factory.mktemp("forecast") / "canyon")
    run_forecast(Project.load(base))
    return base


@pytest.fixture
def forecast_project(forecasted_base, tmp_path) -> Path:
    """A small project whose forecast is already in its cache (a fresh copy for each test)."""
    dst = tmp_path / "canyon"
    shutil.copytree(forecasted_base, dst)
    return dst
