"""Export formats, found through the ``geoloc_studio.exporters`` entry-point group.

The built-in formats are registered in geoloc-studio's own ``pyproject.toml`` through the same
group a plugin uses, so a plugin format is a first-class citizen: its package declares::

    [project.entry-points."geoloc_studio.exporters"]
    shapefile = "my_plugin:EXPORTER"

where ``EXPORTER`` is an :class:`Exporter`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from geoloc_studio.errors import GeolocError


@dataclass(frozen=True)
class Exporter:
    """One export format.

    ``write(ctx, out, options)`` writes the format: for ``kind="file"`` ``out`` is an open file
    (binary when ``binary``, else text), for ``kind="folder"`` an empty folder to fill. It
    returns the lines the CLI prints about what was written. ``options`` holds the CLI's
    ``--option KEY=VALUE`` pairs and flags (``allow_incomplete``).
    """

    name: str
    description: str
    write: Callable[..., list[str]]
    suffix: str = ""
    kind: str = "file"  # "file" or "folder"
    binary: bool = False
    needs: tuple[str, ...] = ("forecast",)

    @property
    def streamable(self) -> bool:
        """Can be written to stdout (``-o -``)."""
        return self.kind == "file" and not self.binary


class UnknownFormat(GeolocError):
    """No exporter of that name is installed."""


def exporters() -> tuple[dict[str, Exporter], dict[str, str]]:
    """Every installed exporter by name, and the plugins that failed to load (name -> why)."""
    from geoloc_studio.plugins import EXPORTERS, load_group

    loaded, problems = load_group(EXPORTERS)
    good: dict[str, Exporter] = {}
    for name, obj in loaded.items():
        if isinstance(obj, Exporter):
            good[name] = obj
        else:
            problems[name] = f"is a {type(obj).__name__}, not a geoloc_studio.export.Exporter"
    return good, problems


def get_exporter(name: str) -> Exporter:
    from geoloc_studio.plugins import EXPORTERS, load_group

    loaded, problems = load_group(EXPORTERS, only=name)
    obj = loaded.get(name.lower())
    if isinstance(obj, Exporter):
        return obj
    if name.lower() in problems:
        raise UnknownFormat(f"the exporter plugin {name!r} failed to load: {problems[name.lower()]}")
    known, _ = exporters()
    raise UnknownFormat(f"no export format {name!r}; installed: {', '.join(sorted(known)) or 'none'}")

