"""Plugins: Python packages that add route importers and commands.

A plugin declares entry points in its own ``pyproject.toml``; geoloc_studio finds them with
``importlib.metadata`` at the moment they are needed, so an installed plugin costs nothing at
start-up. Groups:

- ``geoloc_studio.route_importers``: name = file suffix without the dot (``"nmea"``), value = a
  callable ``(path: Path, layer: str | None) -> (parts: list[ndarray (k, 2)], crs: pyproj.CRS)``.
- ``geoloc_studio.commands``: name = a `geoloc-studio` command (``"view"``), or a group and its
  sub-command joined by a dot (``"drive.generate-sample"``); value = a module with
  ``register(subparsers)`` and ``run(args) -> int``, like those in ``geoloc_studio.cli``. The
  module must stay light to import: it is loaded to build the parser.
- ``geoloc_studio.drive_hints``: any name; value = a callable ``(project_root: Path, drive_name: str)
  -> str | None``, the advice shown when a project drive's file is missing (None: not this plugin's).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from importlib.metadata import entry_points

ROUTE_IMPORTERS = "geoloc_studio.route_importers"
COMMANDS = "geoloc_studio.commands"
DRIVE_HINTS = "geoloc_studio.drive_hints"


@cache
def _group(group: str) -> dict:
    return {ep.name.lower(): ep for ep in entry_points(group=group)}


def route_importer_for(suffix: str) -> Callable | None:
    """The installed route importer for ``suffix`` (``".nmea"`` or ``"nmea"``), if any."""
    ep = _group(ROUTE_IMPORTERS).get(suffix.lower().lstrip("."))
    return ep.load() if ep is not None else None


def commands(group: str | None = None) -> dict:
    """Installed command entry points by name: top-level commands, or the sub-commands of ``group``."""
    out = {}
    for name, ep in _group(COMMANDS).items():
        parent, _, command = name.rpartition(".")
        if (parent or None) == group:
            out[command] = ep
    return out


def drive_hints() -> list[Callable]:
    """The installed missing-drive hints, in name order."""
    return [ep.load() for _name, ep in sorted(_group(DRIVE_HINTS).items())]


def installed() -> dict[str, list[str]]:
    """Every installed plugin entry point, by group."""
    return {group: sorted(_group(group)) for group in (ROUTE_IMPORTERS, COMMANDS, DRIVE_HINTS)}
