"""Per-task results kept on disk so that an interrupted run resumes where it stopped.

A run's parts live in ``OUT.parts/`` beside its output: ``run.json`` holds the run's key (a hash
of its inputs and settings) and each finished task is one ``<task>.npz``, written by the driver
through a temp file and a rename, so a part is either whole or absent. A later run with the same
key skips the tasks whose part exists; a different key starts afresh. Once the output is written
the parts are removed.
"""

from __future__ import annotations

import hashlib
import io
import json
import shutil
from pathlib import Path

import numpy as np

from geoloc_studio.errors import InputError
from geoloc_studio.fsutil import atomic_write_bytes, atomic_write_text


def run_key(*parts) -> str:
    """Hash of JSON-able settings and of input files' sizes and modification times."""
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, Path):
            st = p.stat()
            h.update(f"{p.resolve()}:{st.st_size}:{st.st_mtime_ns}".encode())
        else:
            h.update(json.dumps(p, sort_keys=True, default=str).encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


class PartStore:
    """The ``OUT.parts`` folder of one run."""

    def __init__(self, output: str | Path, key: str):
        self.output = Path(output)
        self.root = self.output.with_name(self.output.name + ".parts")
        self.key = key
        if self.root.exists() and not self.root.is_dir():
            raise InputError(f"{self.root}: exists and is not a folder; remove it to run", self.root)
        manifest = self.root / "run.json"
        previous = None
        if manifest.is_file():
            try:
                previous = json.loads(manifest.read_text()).get("key")
            except (json.JSONDecodeError, OSError):
                previous = None
        if previous != key and self.root.exists():
            for part in self.root.glob("*.npz"):  # another run's parts: never mixed with this one's
                part.unlink()
        self.root.mkdir(parents=True, exist_ok=True)
        atomic_write_text(manifest, json.dumps({"key": key, "output": self.output.name}))

    def _path(self, name: str) -> Path:
        return self.root / f"{name}.npz"

    def done(self, name: str) -> bool:
        return self._path(name).is_file()

    def save(self, name: str, arrays: dict[str, np.ndarray]) -> None:
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        atomic_write_bytes(self._path(name), buf.getvalue())

    def load(self, name: str) -> dict[str, np.ndarray]:
        with np.load(self._path(name), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}

    def remove(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)
