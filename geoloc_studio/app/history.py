"""Undo/redo over immutable snapshots of what the surveyor edits (segments and forecast settings)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Snapshot:
    """One state of the editable project content; ``label`` names the edit that produced it."""

    segments: tuple[Any, ...]
    settings: Any
    label: str = ""


class History:
    """A linear undo stack with a saved marker, so undoing back to the saved state is clean."""

    def __init__(self, initial: Snapshot, limit: int = 500):
        self._states: list[Snapshot] = [initial]
        self._pos = 0
        self._saved = 0
        self._limit = limit

    @property
    def current(self) -> Snapshot:
        return self._states[self._pos]

    @property
    def dirty(self) -> bool:
        return self._pos != self._saved

    @property
    def can_undo(self) -> bool:
        return self._pos > 0

    @property
    def can_redo(self) -> bool:
        return self._pos < len(self._states) - 1

    def push(self, state: Snapshot) -> None:
        """Record an edit; anything that was undone is dropped."""
        del self._states[self._pos + 1 :]
        if self._saved > self._pos:
            self._saved = -1  # the saved state can no longer be reached
        self._states.append(state)
        self._pos += 1
        overflow = len(self._states) - self._limit
        if overflow > 0:
            del self._states[:overflow]
            self._pos -= overflow
            self._saved -= overflow

    def undo(self) -> Snapshot | None:
        """Step back; returns the undone edit's snapshot (for its label) or None."""
        if not self.can_undo:
            return None
        undone = self._states[self._pos]
        self._pos -= 1
        return undone

    def redo(self) -> Snapshot | None:
        if not self.can_redo:
            return None
        self._pos += 1
        return self._states[self._pos]

    def mark_saved(self) -> None:
        self._saved = self._pos
