"""Resumable stages: each stage writes a done-marker atomically once its outputs are complete.

A marker ``<workspace>/<stage>.done.json`` records the stage's config, the hash of its inputs
(the upstream markers) and the sha256 of every output file. A rerun skips a stage whose marker
exists, matches the current config and upstream, and whose outputs are intact; anything else
(no marker after a crash or cancel, a changed setting, a touched output) reruns the stage and
everything after it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

from geoloc_studio.fsutil import atomic_write_text, sha256_file


def config_dict(config: Any) -> dict:
    """A JSON-able dict of a config dataclass (tuples become lists)."""
    return json.loads(json.dumps(dataclasses.asdict(config), default=str))


def stage_key(config: Any, upstream: list[str]) -> str:
    """Hash of a stage's settings and its upstream markers: equal keys mean equal results."""
    blob = json.dumps({"config": config_dict(config), "upstream": upstream}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def marker_path(workspace: Path, stage: str) -> Path:
    return Path(workspace) / f"{stage}.done.json"


def read_marker(workspace: Path, stage: str) -> dict | None:
    """The marker of a finished stage, or None when missing or unreadable."""
    path = marker_path(workspace, stage)
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def is_done(workspace: Path, stage: str, key: str) -> bool:
    """True when ``stage`` finished with this key and its outputs are unchanged."""
    marker = read_marker(workspace, stage)
    if marker is None or marker.get("key") != key:
        return False
    for rel, digest in marker.get("outputs", {}).items():
        path = Path(workspace) / rel
        if not path.is_file() or sha256_file(path) != digest:
            return False
    return True


def mark_done(workspace: Path, stage: str, key: str, outputs: list[Path], info: dict | None = None) -> dict:
    """Write the marker of a finished stage; call only once every output is on disk."""
    workspace = Path(workspace)
    marker = {
        "stage": stage,
        "key": key,
        "outputs": {_rel(Path(p), workspace): sha256_file(p) for p in outputs},
        "info": info or {},
    }
    atomic_write_text(marker_path(workspace, stage), json.dumps(marker, indent=2, sort_keys=True))
    return marker


def note_elapsed(workspace: Path, stage: str, seconds: float) -> None:
    """Add how long the stage took to its marker (reported again when a rerun skips it)."""
    marker = read_marker(workspace, stage)
    if marker is not None:
        marker["elapsed_s"] = round(float(seconds), 3)
        atomic_write_text(marker_path(workspace, stage), json.dumps(marker, indent=2, sort_keys=True))


def _rel(path: Path, workspace: Path) -> str:
    """Outputs inside the workspace are stored relative to it, others (the pack) absolute."""
    try:
        return str(path.resolve().relative_to(workspace.resolve()))
    except ValueError:
        return str(path.resolve())
