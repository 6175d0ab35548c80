"""What a session method changed: the flags the app hands to every pane to redraw.

Its own module, with nothing but the standard library, so that the app's first screen (painted
before numpy, the project model and the panes are imported) can name them.
"""

from __future__ import annotations

import enum


class Change(enum.Flag):
    """What a session method changed (the panes redraw only what depends on it)."""

    NONE = 0
    PROJECT = enum.auto()  # a project was opened: everything
    SEGMENTS = enum.auto()  # segments or settings (the history moved)
    FORECAST = enum.auto()
    CURSOR = enum.auto()
    SELECTION = enum.auto()  # the selected segment
    SKY = enum.auto()  # epoch, shown constellations, track span
    CHECKS = enum.auto()
    DRIVES = enum.auto()  # the drives, the selected drive, the track shown
    JOBS = enum.auto()
    SAVED = enum.auto()
    RASTER = enum.auto()  # the DSM overview arrived (read after the first full screen)

    @classmethod
    def everything(cls) -> Change:
        out = cls.NONE
        for c in cls:
            out |= c
        return out
