"""The key of a project's cached forecast: a hash of every input file's bytes and the settings.

Its own module, with nothing but the standard library, so that the app can tell whether the
cached forecast (and its summary, :mod:`geoloc_studio.forecast.glance`) fits the project before
numpy is imported.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from geoloc_studio.fsutil import sha256_file

CACHE_FILE = "forecast.npz"
#: Bumped whenever the computation changes in a way that makes old caches wrong.
ALGORITHM_VERSION = "forecast-4"  # 4: the antenna stands on a low step of the DSM under it


def _settings_snapshot(project) -> dict:
    f = project.model.forecast
    snap = f.model_dump(mode="json")
    snap["crs"] = project.model.crs
    return snap


def _file_digest(path: Path) -> str:
    try:
        return sha256_file(path)
    except FileNotFoundError:
        return "missing"
    except OSError:  # a folder, a symlink loop: reported by the reader that opens it
        return "unreadable"


def inputs_hash(project) -> str:
    """Hash of the forecast's inputs: file contents (DSM, DTM, elements, route) and settings."""
    inp = project.model.inputs
    files = [*inp.dsm, *([inp.dtm] if inp.dtm else []), *inp.elements, inp.route.path]
    h = hashlib.sha256(ALGORITHM_VERSION.encode())
    h.update(json.dumps(_settings_snapshot(project), sort_keys=True).encode())
    h.update(json.dumps(inp.route.layer).encode())
    for rel in files:
        h.update(rel.encode() + b"\0" + _file_digest(project.resolve(rel)).encode())
    return h.hexdigest()
