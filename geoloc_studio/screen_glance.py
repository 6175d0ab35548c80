"""The app's start screen kept for a project's next start: its file, its key (standard library only).

Session 6's forecast glance took numpy off the way to the full screen; what was left before it
was the project model itself (pydantic's import and the model's classes: 0.15-0.2 s of CPU, the
first frame waiting on the open worker). So the screen a fresh start draws (the Overview's
inputs, the forecast's state and summary, the settings as text, the status line and the title;
computed by :func:`geoloc_studio.forecast.start_screen.start_screen`) is kept in
``PROJECT/cache/app_screen_glance.json`` by whoever opens or writes the project: the app at an
open and at every save, the CLI commands that save the project, a map build recording itself.
The next start draws it in its first frame, without the project model, when it fits, i.e. when
everything that screen was computed from is unchanged:

- ``project.toml``'s text (loading and validating it is a function of that text alone): the
  text the model was read from or written as, not the file read again (a save by another
  process in between must not key our screen to its file);
- the project's folder (the title and the paths shown);
- the forecast's glance file's bytes and the size and time of every file its inputs hash reads
  (DSM, DTM, elements, route): the summary shows the forecast only if it fits those files;
- :data:`VERSION` and the package's version (what the app computes from them).

The app's open worker then loads and validates the project as before: the keys stay greyed and
the CRS marked "checking" until it has, the screen is redrawn from the model (the same content),
and an error replaces the glance. A project whose open reported errors keeps no glance.

A module of its own beside the packages (no project model: the app's first frame
imports it) that every writer of the project file can reach, the map builds included.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from pathlib import Path

from geoloc_studio import __version__
from geoloc_studio.errors import GeolocError
from geoloc_studio.fsutil import atomic_write_bytes

GLANCE_FILE = "app_screen_glance.json"
#: Bumped whenever what the start screen shows, or how it is computed, changes.
VERSION = 1


def project_file(path: Path) -> Path:
    """The project file of ``path``, a project's folder or its ``project.toml``."""
    return path if path.suffix == ".toml" else path / "project.toml"


def _sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def _text_sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _file_text_sha256(path: Path) -> str | None:
    # Read as the project model reads it (UTF-8, universal newlines): the key is the text's.
    try:
        return _text_sha256(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError):
        return None


def _stat(path: str) -> list[int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]


def _key(file: Path, text_sha256: str | None, forecast_glance: Path, inputs: list[str]) -> dict:
    return {
        "version": [VERSION, __version__],
        "project_file": text_sha256,
        "folder": str(file.parent.resolve()),
        "forecast_glance": _sha256(forecast_glance),
        "inputs": {p: _stat(p) for p in inputs},
    }


def glance_path(path: Path) -> Path:
    """Where the screen glance of the project at ``path`` (a folder or its ``project.toml``) is kept."""
    return project_file(Path(path)).parent / "cache" / GLANCE_FILE


def load_screen(path: Path) -> dict | None:
    """The screen kept for the project at ``path``, if it still fits it; None otherwise (no
    glance, a damaged one, or anything it was computed from changed)."""
    file = project_file(Path(path))
    try:
        glance = json.loads(glance_path(path).read_text(encoding="utf-8"))
        key, screen = dict(glance["key"]), glance["screen"]
        forecast_glance = Path(key.pop("forecast_glance_file"))
        fits = key == _key(file, _file_text_sha256(file), forecast_glance, list(key["inputs"]))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    # A screen of the wrong shape (a damaged or hand-edited file that kept its key) would fail
    # half-way through the first frame: not drawn, the start draws from the model instead.
    return screen if fits and _drawable(screen) else None


def _strs(*values) -> bool:
    return all(isinstance(v, str) for v in values)


def _str_pairs(rows) -> bool:
    return isinstance(rows, list) and all(isinstance(r, list) and len(r) == 2 and _strs(*r) for r in rows)


def _summary_row(row) -> bool:
    if not (isinstance(row, list) and len(row) == 2 and _strs(row[0])):
        return False
    value = row[1]
    return _strs(value) or (isinstance(value, dict) and _strs(value.get("head"))
                            and all(isinstance(value.get(k), list) and _strs(*value[k]) for k in ("pairs", "notes")))


def _drawable(screen) -> bool:
    """Whether ``screen`` has the shape the app's ``show_glance`` draws (what :func:`save_screen` wrote)."""
    if not isinstance(screen, dict) or not isinstance(screen.get("overview"), dict):
        return False
    status, overview = screen.get("status"), screen["overview"]
    head, summary = overview.get("head"), overview.get("summary")
    return (isinstance(status, list) and len(status) == 4 and _strs(status[0]) and isinstance(status[1], bool)
            and isinstance(status[2], int | float) and not isinstance(status[2], bool)
            and (status[3] is None or _strs(status[3]))
            and isinstance(head, list) and len(head) == 4 and _strs(*head[:3]) and _str_pairs(head[3])
            and isinstance(overview.get("cached"), bool) and _str_pairs(overview.get("settings"))
            and (summary is None or (isinstance(summary, list) and all(_summary_row(r) for r in summary))))


def save_screen(project, forecast_glance: Path, screen: dict) -> None:
    """Keep ``screen`` (what a fresh start of ``project``, validated, draws) for its next start,
    keyed to the text ``project`` was read from or written as; ``forecast_glance``: the
    forecast's glance file the summary came from (or would have: its bytes are in the key)."""
    inp = project.model.inputs
    inputs = [str(project.resolve(p)) for p in [*inp.dsm, *([inp.dtm] if inp.dtm else []), *inp.elements,
                                                 inp.route.path]]
    text = project.text
    key = _key(project.file, _text_sha256(text) if text is not None else _file_text_sha256(project.file),
               forecast_glance, inputs)
    key["forecast_glance_file"] = str(forecast_glance)
    data = json.dumps({"key": key, "screen": screen}, indent=1, sort_keys=True).encode()
    path = glance_path(project.file)
    with contextlib.suppress(OSError):
        if path.read_bytes() == data:
            return
    # A read-only project: its next start draws the screen once the model has loaded, as before.
    with contextlib.suppress(OSError, GeolocError):
        atomic_write_bytes(project.cache_dir / GLANCE_FILE, data)


def forget_screen(project) -> None:
    """No screen kept for ``project`` (its open reported an error, or its start screen cannot be
    computed without reading the route: the next start draws from the model again)."""
    with contextlib.suppress(OSError):
        glance_path(project.file).unlink(missing_ok=True)
