"""`geoloc-studio open PROJECT` (also `geoloc-studio PROJECT`): the Textual app, imported only when run."""

from __future__ import annotations

import argparse
import gc
from pathlib import Path

from geoloc_studio.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("open", help="open a project in the interactive app (also: geoloc-studio PROJECT)")
    p.add_argument("project", help="project folder or project.toml")
    p.set_defaults(func=run)


def run_app(path: Path, run_forecast: bool = False) -> int:
    """The app on ``path``; a project that does not open ends it, and its error is raised here.

    The project is read (and checked) in the app, while its first screen already shows what
    ``project.toml`` says: reading it here first held the terminal blank for the project model and PROJ.

    Python's cycle collector is paused until the app has started (its settings editable): start-up
    allocates about 200,000 objects that live as long as the app (Textual's classes,
    the widgets, their styles), and the collections they triggered traversed them again and again,
    60-75 ms of CPU before the full screen (docs/app.md, session 10). They are then frozen
    (:func:`_resume_collector`).
    """
    gc.disable()
    try:
        from geoloc_studio.app.studio import GeolocApp

        app = GeolocApp(path, run_forecast=run_forecast)
        app.exit_on_startup_error = True
        app.on_started = _resume_collector
        app.run()
    finally:
        gc.enable()
    if app.startup_error is not None:
        raise app.startup_error
    return app.return_code or 0


def _resume_collector() -> None:
    # Frozen, start-up's objects are left out of every later collection: re-enabled alone, the
    # collector's next run traversed all of them at once (about 0.1 s, just as the settings became
    # editable). The price: the ~10,000 objects start-up left in garbage cycles stay allocated.
    gc.freeze()
    gc.enable()


def run(args) -> int:
    path = Path(args.project)
    if not path.exists():
        raise UsageError(f"{path}: no such project folder or file")
    return run_app(path)
