"""Argument types and output helpers shared by several command modules."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from datetime import UTC, datetime


def iso_with_offset(text: str) -> datetime:
    """An ISO 8601 time that must carry its UTC offset (project time windows are never guessed)."""
    value = datetime.fromisoformat(text.replace("Z", "+00:00"))
    if value.tzinfo is None:
        raise argparse.ArgumentTypeError(f"{text!r} needs a UTC offset, e.g. 2022-02-04T06:00:00Z")
    return value


def iso_utc(text: str) -> datetime:
    """An ISO 8601 time, read as UTC when it has no offset."""
    try:
        value = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not ISO 8601 (e.g. 2022-02-04T06:00:00Z)") from None
    return (value if value.tzinfo else value.replace(tzinfo=UTC)).astimezone(UTC)


def add_geoid_option(p: argparse.ArgumentParser) -> None:
    from geoloc_studio.cli.argtypes import float_range

    p.add_argument("--geoid-height-m", type=float_range(-110, 90), default=None, metavar="M",
                   help="geoid height above the WGS84 ellipsoid, subtracted from GNSS altitudes "
                        "(default: the project's mapping.geoid_height_m; London ~45.9)")


def percent_printer(quiet: bool, every_s: float = 10.0) -> Callable[[float, str], None]:
    """A progress callback that prints a line to stderr each time the whole percentage changes,
    and at least every ``every_s`` while a long step reports it is still working."""
    import time

    last, last_t = -1, 0.0

    def show(fraction: float, message: str) -> None:
        nonlocal last, last_t
        pct = int(fraction * 100)
        now = time.monotonic()
        if not quiet and (pct != last or now - last_t >= every_s):
            last, last_t = pct, now
            print(f"[{pct:3d}%] {message}", file=sys.stderr, flush=True)
    return show


def add_max_hours_option(p: argparse.ArgumentParser) -> None:
    """``--max-hours H``: the time budget of a command that can run long (see geoloc_studio.budget)."""
    from geoloc_studio.budget import DEFAULT_MAX_HOURS
    from geoloc_studio.cli.argtypes import positive_float

    p.add_argument("--max-hours", type=positive_float, default=DEFAULT_MAX_HOURS, metavar="H",
                   help=f"refuse work estimated above H hours before starting it (default {DEFAULT_MAX_HOURS:g}); "
                        "estimates over a minute are printed")


def note_printer(text: str) -> None:
    """Where commands print a long job's time estimate: stderr, so stdout stays the output."""
    print(f"note: {text}", file=sys.stderr, flush=True)
