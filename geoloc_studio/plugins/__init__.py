"""Plugins: Python packages that add route importers, DSM sources, drive decoders and exporters.

A plugin declares entry points in its own ``pyproject.toml``; geoloc_studio finds them with
``importlib.metadata`` at the moment they are needed, so an installed plugin costs nothing at
start-up. Groups:

- ``geoloc_studio.route_importers``: name = file suffix without the dot (``"nmea"``), value = a
  callable ``(path: Path, layer: str | None) -> (parts: list[ndarray (k, 2)], crs: pyproj.CRS)``.
"""

from __future__ import annotations

from functools import lru_cache
from importlib.metadata import entry_points
from typing import Callable

ROUTE_IMPORTERS = "geoloc_studio.route_importers"


@lru_cache(maxsize=None)
def _group(group: str) -> dict:
    return {ep.name.lower(): ep for ep in entry_points(group=group)}


def route_importer_for(suffix: str) -> Callable | None:
    """The installed route importer for ``suffix`` (``".nmea"`` or ``"nmea"``), if any."""
    ep = _group(ROUTE_IMPORTERS).get(suffix.lower().lstrip("."))
    return ep.load() if ep is not None else None


def installed() -> dict[str, list[str]]:
    """Every installed plugin entry point, by group."""
    return {ROUTE_IMPORTERS: sorted(_group(ROUTE_IMPORTERS))}


EXPORTERS = "geoloc_studio.exporters"


def load_group(group: str, only: str | None = None) -> tuple[dict[str, object], dict[str, str]]:
    """Load the entry points of ``group`` (or just the one named ``only``): ``(objects, problems)``.

    A plugin that fails to import is not fatal: it is left out of ``objects`` and ``problems``
    says why, by name, so a listing can show it and everything else keeps working.
    """
    loaded: dict[str, object] = {}
    problems: dict[str, str] = {}
    for name, ep in sorted(_group(group).items()):
        if only is not None and name != only.lower():
            continue
        try:
            loaded[name] = ep.load()
        except Exception as exc:  # noqa: BLE001 - any error in a third-party import is the plugin's
            problems[name] = f"{ep.value}: {type(exc).__name__}: {exc}"
    return loaded, problems
