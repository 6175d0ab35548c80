"""argparse ``type=`` functions shared by every command: a number on the command line is
checked where it is parsed, so that ``--spacing-m 0``, ``--margin-m nan`` or ``--every -3``
get a usage error naming the option instead of a silently wrong result or a traceback.
(Times are parsed by :mod:`geoloc_studio.cli.options`.)

    >>> p.add_argument("--step-s", type=argtypes.int_range(1, 86400), default=300)
"""

from __future__ import annotations

import argparse
import math


def _number(text: str, kind=float):
    try:
        value = kind(text)
    except (TypeError, ValueError):
        noun = "a whole number" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"{text!r} is not {noun}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def float_range(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
                hi_open: bool = False):
    """A finite float within [lo, hi] (``lo_open``/``hi_open``: excluding the bound)."""
    def parse(text: str) -> float:
        value = _number(text, float)
        _within(text, value, lo, hi, lo_open, hi_open)
        return value
    parse.__name__ = "number"
    return parse


def int_range(lo: int | None = None, hi: int | None = None):
    """A whole number within [lo, hi]."""
    def parse(text: str) -> int:
        value = _number(text, int)
        _within(text, value, lo, hi, False, False)
        return value
    parse.__name__ = "whole number"
    return parse


def _within(text, value, lo, hi, lo_open, hi_open) -> None:
    low_bad = lo is not None and (value <= lo if lo_open else value < lo)
    high_bad = hi is not None and (value >= hi if hi_open else value > hi)
    if low_bad or high_bad:
        left = "" if lo is None else f"{'>' if lo_open else '>='} {lo:g}"
        right = "" if hi is None else f"{'<' if hi_open else '<='} {hi:g}"
        raise argparse.ArgumentTypeError(f"{text} must be {' and '.join(x for x in (left, right) if x)}")


positive_float = float_range(0, lo_open=True)
non_negative_float = float_range(0)
positive_int = int_range(1)
latitude_deg = float_range(-90, 90)
longitude_deg = float_range(-180, 360)


#: 36 000 rays per point: finer than any DSM cell seen from 500 m
MIN_AZIMUTH_STEP_DEG = 0.01


def azimuth_step_deg(text: str) -> float:
    """A step in degrees that divides 360 (the project file's rule for forecast.azimuth_step_deg)."""
    value = _number(text, float)
    n = 360.0 / value if value > 0 else 0.0
    if not (MIN_AZIMUTH_STEP_DEG <= value <= 90 and abs(n - round(n)) < 1e-9):
        raise argparse.ArgumentTypeError(f"{text} must be >= {MIN_AZIMUTH_STEP_DEG:g}, <= 90 and divide 360 (e.g. 1, 2, 5)")
    return value
