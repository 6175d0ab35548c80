"""Plugins: Python packages that add route importers, DSM sources, element sources, drive decoders,
exporters, commands and drive hints.

A plugin declares entry points in its own ``pyproject.toml``; geoloc_studio lists them from the
installed packages' metadata (``importlib.metadata``, no plugin code runs) and imports one only
when it is used, so an installed plugin costs nothing at start-up. A plugin that fails to import
or is not what its group expects is reported (:func:`problems`) and skipped; it never stops the
command that looked for it. One mechanism serves every group; the groups and what each entry
point's object must be (see docs/plugins.md):

- ``geoloc_studio.route_importers``: name = file suffix without the dot (``"nmea"``), value = a
  callable ``(path: Path, layer: str | None) -> (parts: list[ndarray (k, 2)], crs: pyproj.CRS)``.
- ``geoloc_studio.dsm_sources``: name = source kind (``"footprints"``), value = a callable
  ``(path: Path, *, crs, cell_m: float, bounds=None, **options) -> (z_m: ndarray (rows, cols)
  float32 nan = no data, transform: affine.Affine, crs: pyproj.CRS)``.
- ``geoloc_studio.element_sources``: name = file suffix without the dot, value = a callable
  ``(path: Path) -> str``: the element sets as 3LE text (name line, TLE line 1, TLE line 2),
  then checked like any element file.
- ``geoloc_studio.drive_decoders``: name = an MCAP message encoding the reader does not know
  (it knows ``cdr``, ``protobuf``, ``json``), value = a callable ``(schema) -> decode`` where
  ``decode(data: bytes)`` returns the message as a dict or object with the fields of the ROS 2 or
  Foxglove schema it stands for.
- ``geoloc_studio.exporters``: name = export format, value = a callable (see docs/plugins.md).
- ``geoloc_studio.commands``: name = a `geoloc-studio` command (``"view"``), or a group and its
  sub-command joined by a dot (``"drive.generate-sample"``); value = a module with
  ``register(subparsers)`` and ``run(args) -> int``, like those in ``geoloc_studio.cli``. The
  module must stay light to import: it is loaded to build the parser.
- ``geoloc_studio.drive_hints``: any name; value = a callable ``(project_root: Path, drive_name: str)
  -> str | None``, the advice shown when a project drive's file is missing (None: not this plugin's).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from importlib.metadata import EntryPoint, entry_points
from typing import Any

PREFIX = "geoloc_studio."
ROUTE_IMPORTERS = PREFIX + "route_importers"
DSM_SOURCES = PREFIX + "dsm_sources"
ELEMENT_SOURCES = PREFIX + "element_sources"
DRIVE_DECODERS = PREFIX + "drive_decoders"
EXPORTERS = PREFIX + "exporters"
COMMANDS = PREFIX + "commands"
DRIVE_HINTS = PREFIX + "drive_hints"
GROUPS = (ROUTE_IMPORTERS, DSM_SOURCES, ELEMENT_SOURCES, DRIVE_DECODERS, EXPORTERS, COMMANDS, DRIVE_HINTS)
# Groups whose objects are not callables (modules, Exporter records): their consumer checks the type.
_MODULE_GROUPS = (COMMANDS, EXPORTERS)


@dataclass(frozen=True)
class PluginInfo:
    """One installed entry point, read from metadata only."""

    group: str
    name: str
    value: str  # "module:attribute"
    distribution: str
    version: str


@dataclass(frozen=True)
class PluginProblem:
    group: str
    name: str
    distribution: str
    error: str


_problems: dict[tuple[str, str], PluginProblem] = {}


def _full(group: str) -> str:
    return group if group.startswith(PREFIX) else PREFIX + group


@cache
def _group(group: str) -> dict[str, EntryPoint]:
    return {ep.name.lower(): ep for ep in entry_points(group=group)}


def _info(group: str, ep: EntryPoint) -> PluginInfo:
    dist = getattr(ep, "dist", None)
    return PluginInfo(group, ep.name, ep.value, dist.name if dist else "?", dist.version if dist else "?")


def installed(group: str | None = None) -> dict[str, list[PluginInfo]]:
    """Every installed plugin entry point by group (all groups, or ``group``), without importing any."""
    groups = GROUPS if group is None else (_full(group),)
    return {g: sorted((_info(g, ep) for ep in _group(g).values()), key=lambda p: p.name) for g in groups}


def load(group: str, name: str) -> Callable | None:
    """The object of plugin ``name`` in ``group``, imported now; None when no such plugin is
    installed or when it is broken (then recorded in :func:`problems`)."""
    group = _full(group)
    ep = _group(group).get(name.lower().lstrip("."))
    if ep is None:
        return None
    return _load(group, ep)


def load_all(group: str) -> dict[str, Callable]:
    """Every working plugin of ``group`` by name; broken ones are skipped and recorded."""
    group = _full(group)
    loaded = {name: _load(group, ep) for name, ep in _group(group).items()}
    return {name: obj for name, obj in loaded.items() if obj is not None}


def load_group(group: str, only: str | None = None) -> tuple[dict[str, Any], dict[str, str]]:
    """The plugins of ``group`` (or just the one named ``only``) imported now: ``(objects, problems)``,
    ``problems`` saying by name why a broken one was left out, so a listing can show it."""
    group = _full(group)
    loaded: dict[str, Any] = {}
    failed: dict[str, str] = {}
    for name, ep in sorted(_group(group).items()):
        if only is not None and name != only.lower():
            continue
        obj = _load(group, ep)
        if obj is None:
            failed[name] = f"{ep.value}: {_problems[(group, ep.name)].error}"
        else:
            loaded[name] = obj
    return loaded, failed


def _load(group: str, ep: EntryPoint) -> Any:
    try:
        obj = ep.load()
    except Exception as exc:  # noqa: BLE001 - a plugin's bug must not stop the command: report it, skip it
        _record(group, ep, f"{type(exc).__name__}: {exc}")
        return None
    if group not in _MODULE_GROUPS and not callable(obj):
        _record(group, ep, f"{ep.value} is a {type(obj).__name__}, not a callable")
        return None
    return obj


def _record(group: str, ep: EntryPoint, error: str) -> None:
    info = _info(group, ep)
    _problems[(group, ep.name)] = PluginProblem(group, ep.name, info.distribution, error)


def problems() -> list[PluginProblem]:
    """Plugins that failed to load in this process (each reported once, then skipped)."""
    return list(_problems.values())


def check(group: str | None = None) -> list[PluginProblem]:
    """Import every plugin (of ``group``) to find the broken ones: for `geoloc-studio plugins --check`."""
    for g in GROUPS if group is None else (_full(group),):
        load_all(g)
    return [p for p in problems() if group is None or p.group == _full(group)]


def route_importer_for(suffix: str) -> Callable | None:
    """The installed route importer for ``suffix`` (``".nmea"`` or ``"nmea"``), if any."""
    return load(ROUTE_IMPORTERS, suffix)


def commands(group: str | None = None) -> dict[str, EntryPoint]:
    """Installed command entry points by name: top-level commands, or the sub-commands of ``group``."""
    out = {}
    for name, ep in _group(COMMANDS).items():
        parent, _, command = name.rpartition(".")
        if (parent or None) == group:
            out[command] = ep
    return out


def load_commands(group: str | None = None) -> dict:
    """The command modules of :func:`commands`, loaded. A plugin that fails to import is left out
    with a warning on stderr naming it, so one broken plugin cannot take the whole CLI down."""
    import sys

    out = {}
    for name, ep in commands(group).items():
        module = _load(COMMANDS, ep)
        if module is None:
            shown = f"{group} {name}" if group else name
            print(f"geoloc-studio: plugin command {shown!r} ({ep.value}) cannot be loaded: "
                  f"{_problems[(COMMANDS, ep.name)].error}", file=sys.stderr)
        else:
            out[name] = module
    return out


def drive_hints() -> list[Callable]:
    """The installed missing-drive hints that load, in name order."""
    return [obj for _name, obj in sorted(load_all(DRIVE_HINTS).items())]
