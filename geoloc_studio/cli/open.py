"""`geoloc-studio open PROJECT` (also `geoloc-studio PROJECT`): the Textual app, imported only when run."""

from __future__ import annotations

import argparse
from pathlib import Path

from geoloc_studio.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("open", help="open a project in the interactive app (also: geoloc-studio PROJECT)")
    p.add_argument("project", help="project folder or project.toml")
    p.set_defaults(func=run)


def run_app(path: Path, run_forecast: bool = False) -> int:
    from geoloc_studio.app.studio import GeolocApp

    GeolocApp(path, run_forecast=run_forecast).run()
    return 0


def run(args) -> int:
    path = Path(args.project)
    if not path.exists():
        raise UsageError(f"{path}: no such project folder or file")
    from geoloc_studio.project import Project

    Project.load(path)  # bad project files are reported here, before the screen switches
    return run_app(path)
