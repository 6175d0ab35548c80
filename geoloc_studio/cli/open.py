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
    """The app on ``path``; a project that does not open ends it, and its error is raised here.

    The project is read (and checked) in the app, while its first screen already shows what
    ``project.toml`` says: reading it here first held the terminal blank for pydantic and PROJ.
    """
    from geoloc_studio.app.studio import GeolocApp

    app = GeolocApp(path, run_forecast=run_forecast)
    app.exit_on_startup_error = True
    app.run()
    if app.startup_error is not None:
        raise app.startup_error
    return app.return_code or 0


def run(args) -> int:
    path = Path(args.project)
    if not path.exists():
        raise UsageError(f"{path}: no such project folder or file")
    return run_app(path)
