"""What ``project.toml`` says, read with ``tomllib`` before the project model loads.

The Overview's inputs panel shows it in the first frame, while the open worker reads and checks
the project: the terminal shows the project at once instead of after numpy and the project model.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

PROJECT_FILE = "project.toml"


@dataclass(frozen=True)
class ProjectPeek:
    """What the first frame shows of a project, read without validating it (that comes next)."""

    name: str
    folder: str
    description: str
    crs: str
    route: str
    dsm: str
    dtm: str
    elements: str
    drives: str  # the drives' names, as the Overview lists them
    window: str


def peek_project(path: Path) -> ProjectPeek | None:
    """The project file at ``path`` (a folder or its ``project.toml``) in a few words; None when it
    cannot be read: the real load reports why."""
    file = path / PROJECT_FILE if path.is_dir() else path
    try:
        data = tomllib.loads(file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None

    def table(key: str) -> dict:
        value = data.get(key)
        return value if isinstance(value, dict) else {}

    def words(value) -> str:
        if isinstance(value, datetime):
            return value.strftime("%Y-%m-%d %H:%M")
        if isinstance(value, list):
            return ", ".join(str(v) for v in value)
        return "" if value is None else str(value)

    inputs, forecast = table("inputs"), table("forecast")
    route = inputs.get("route")
    drives = inputs.get("drives")
    start, end = forecast.get("start_utc"), forecast.get("end_utc")
    return ProjectPeek(
        name=words(data.get("name")) or file.parent.name,
        folder=file.parent.name,
        description=words(data.get("description")),
        crs=words(data.get("crs")),
        route=words(route.get("path") if isinstance(route, dict) else route),
        dsm=words(inputs.get("dsm")),
        dtm=words(inputs.get("dtm")),
        elements=words(inputs.get("elements")),
        drives=", ".join(words(d.get("name")) for d in drives if isinstance(d, dict)) if isinstance(drives, list) else "",
        window=f"{words(start)} .. {words(end)} UTC" if start and end else "",
    )
