"""The one exception family the shells (CLI, app) catch and show without a traceback."""

from __future__ import annotations

from pathlib import Path


class GeolocError(Exception):
    """A problem with the user's input or environment, worded for the user.

    ``path`` names the file at fault when there is one; the message already contains it.
    """

    def __init__(self, message: str, path: str | Path | None = None):
        super().__init__(message)
        self.path = Path(path) if path is not None else None


class InputError(GeolocError):
    """An input file is missing, unreadable or malformed."""


class UsageError(GeolocError):
    """Bad command-line usage (a wrong option value, a missing choice): the CLI exits with code 2."""


class CancelledError(GeolocError):
    """A long job was cancelled by the user."""
