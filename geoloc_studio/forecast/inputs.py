"""The key of a project's cached forecast: a hash of every input file's bytes and the settings.

Its own module, with nothing but the standard library, so that the app can tell whether the
cached forecast (and its summary, :mod:`geoloc_studio.forecast.glance`) fits the project before
numpy is imported.

Each file's digest is kept in ``cache/input_digests.json``, keyed by the file's device, inode,
size and modification and change times, so that a city's DSM tiles (gigabytes) are read once,
not at every app start and every forecast's cache check. A file written again gets a new change
time, which no program can set back. A digest is only kept for a file that last changed at least
:data:`SETTLED_S` before it was read: a file rewritten within the same timestamp tick as that read
would keep its times (git's "racy" files), so such a file is read again next time.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
from pathlib import Path

from geoloc_studio.errors import GeolocError
from geoloc_studio.fsutil import atomic_write_bytes, sha256_file

CACHE_FILE = "forecast.npz"
#: Bumped whenever the computation changes in a way that makes old caches wrong.
ALGORITHM_VERSION = "forecast-4"  # 4: the antenna stands on a low step of the DSM under it


def _settings_snapshot(project) -> dict:
    f = project.model.forecast
    snap = f.model_dump(mode="json")
    snap["crs"] = project.model.crs
    return snap


DIGESTS_FILE = "input_digests.json"
#: How long before it is read a file must have last changed for its digest to be kept.
SETTLED_S = 2.0


def _stat_key(st: os.stat_result) -> list[int]:
    return [st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns]


def _load_digests(path: Path) -> dict:
    try:
        kept = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return {}
    return kept if isinstance(kept, dict) else {}


def _file_digest(path: Path, kept: dict) -> str:
    """The sha256 of ``path``'s bytes: from ``kept`` when the file is unchanged since it was
    read, else read now (and put in ``kept`` when it had settled)."""
    try:
        st = path.stat()
        name = str(path.resolve())
        entry = kept.get(name)
        if isinstance(entry, list) and len(entry) == 2 and entry[0] == _stat_key(st):
            return entry[1]
        read_at_ns = time.time_ns()
        digest = sha256_file(path)
    except FileNotFoundError:
        return "missing"
    except OSError:  # a folder, a symlink loop: reported by the reader that opens it
        return "unreadable"
    if read_at_ns - max(st.st_mtime_ns, st.st_ctime_ns) >= SETTLED_S * 1e9:
        kept[name] = [_stat_key(st), digest]
    return digest


def inputs_hash(project) -> str:
    """Hash of the forecast's inputs: file contents (DSM, DTM, elements, route) and settings."""
    inp = project.model.inputs
    files = [*inp.dsm, *([inp.dtm] if inp.dtm else []), *inp.elements, inp.route.path]
    h = hashlib.sha256(ALGORITHM_VERSION.encode())
    h.update(json.dumps(_settings_snapshot(project), sort_keys=True).encode())
    h.update(json.dumps(inp.route.layer).encode())
    kept = _load_digests(project.root / "cache" / DIGESTS_FILE)
    before = dict(kept)
    for rel in files:
        h.update(rel.encode() + b"\0" + _file_digest(project.resolve(rel), kept).encode())
    if kept != before:
        # (a read-only project, or a cache folder that is not ours, reads its inputs again next time)
        with contextlib.suppress(OSError, GeolocError):
            atomic_write_bytes(project.cache_dir / DIGESTS_FILE, json.dumps(kept, sort_keys=True).encode())
    return h.hexdigest()
