"""What the studio keeps between runs for the user (not the project): recent projects and the theme.

One JSON file, ``$XDG_CONFIG_HOME/geoloc-studio/studio.json`` (``~/.config/...`` when the
variable is unset or not absolute, as the XDG base directory spec says). It is written
atomically; a file that cannot be read or parsed is ignored (and named in the log), never
fatal and never overwritten until the user changes something.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

RECENT_MAX = 10
FILE_NAME = "studio.json"


def config_dir() -> Path:
    xdg = os.environ.get("XDG_CONFIG_HOME", "")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".config"
    return base / "geoloc-studio"


@dataclass
class UserConfig:
    recent: list[str] = field(default_factory=list)  # project folders, newest first
    theme: str | None = None
    path: Path = field(default_factory=lambda: config_dir() / FILE_NAME)

    @classmethod
    def load(cls, path: Path | None = None) -> tuple[UserConfig, str | None]:
        """The saved config and a warning (None: read fine, or no file yet)."""
        path = path or config_dir() / FILE_NAME
        try:
            raw = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return cls(path=path), None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            return cls(path=path), f"{path}: not readable, ignored ({exc})"
        if not isinstance(raw, dict):
            return cls(path=path), f"{path}: not a JSON object, ignored"
        recent = raw.get("recent", [])
        theme = raw.get("theme")
        bad = []
        if not isinstance(recent, list) or not all(isinstance(p, str) for p in recent):
            bad.append("recent is not a list of folders")
            recent = []
        if theme is not None and not isinstance(theme, str):
            bad.append("theme is not a name")
            theme = None
        note = f"{path}: {'; '.join(bad)}: ignored" if bad else None
        return cls(recent=recent[:RECENT_MAX], theme=theme, path=path), note

    def save(self) -> None:
        from geoloc_studio.fsutil import atomic_write_text

        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.path, json.dumps({"recent": self.recent, "theme": self.theme}, indent=2) + "\n")

    def add_recent(self, folder: Path) -> None:
        """Put ``folder`` first in the recent projects (once)."""
        key = str(Path(folder).resolve())
        self.recent = [key, *[p for p in self.recent if p != key][: RECENT_MAX - 1]]

    def existing_recent(self) -> list[Path]:
        """The recent projects whose project.toml is still there."""
        return [Path(p) for p in self.recent if (Path(p) / "project.toml").is_file()]
