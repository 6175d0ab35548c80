"""The forecast against time: what one sample sees epoch by epoch, and when a segment has GNSS.

:func:`time_of_day` is computed once per forecast result and fix rule (one pass over the
``(n, e)`` arrays); :meth:`TimeOfDay.at_sample` and :meth:`TimeOfDay.over_segment` then only
index into it, so a viewer can call them on every cursor move.

The fix rule is :func:`geoloc_studio.forecast.visibility.fix_mask`, the one behind the forecast's
availability: a sample's ``availability`` is the mean over the epochs of the ``fix`` shown here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geoloc_studio.forecast.result import ForecastResult
from geoloc_studio.forecast.segments import samples_inside
from geoloc_studio.forecast.visibility import fix_mask


@dataclass(frozen=True)
class SampleSeries:
    """One route sample over the forecast window (``e`` epochs, ``c`` constellations)."""

    chainage_m: float
    times_utc: np.ndarray  # (e,) datetime64[s]
    constellations: tuple[str, ...]  # the selected constellations of the forecast, stacking order
    usable: np.ndarray  # (c, e) usable satellites of each constellation; they add up to ``total``
    pdop: np.ndarray  # (e,) inf where the usable satellites give no solution
    fix: np.ndarray  # (e,) bool
    min_satellites: int
    max_pdop: float

    @property
    def total(self) -> np.ndarray:
        """(e,) usable satellites of all selected constellations (the count the fix rule uses)."""
        return self.usable.sum(axis=0)

    @property
    def fix_share(self) -> float:
        """Share of the epochs with a fix (the sample's availability under this rule)."""
        return float(self.fix.mean()) if self.fix.size else 0.0


@dataclass(frozen=True)
class SegmentSeries:
    """A stretch of route over the forecast window: per epoch, the share of its length with a fix."""

    start_m: float
    end_m: float
    times_utc: np.ndarray  # (e,)
    share_fix: np.ndarray  # (e,) 0..1, weighted by the length each sample stands for
    n_samples: int  # route samples inside the stretch

    @property
    def all_fix(self) -> np.ndarray:
        """(e,) bool: every sample of the stretch has a fix."""
        return self.share_fix >= 1.0 - 1e-9

    def best_window(self) -> tuple[int, int]:
        """Epochs ``[first, stop)`` of the longest run at the best share (ties: the earliest).

        This is when to drive through the stretch: with GNSS over all of it if the best share
        is 1, else over as much of it as the forecast ever gives.
        """
        if not self.share_fix.size:
            return 0, 0
        runs = _runs(self.share_fix >= self.share_fix.max() - 1e-9)
        return max(runs, key=lambda r: (r[1] - r[0], -r[0]))

    def open_windows(self) -> list[tuple[int, int]]:
        """Every run of epochs ``[first, stop)`` with a fix over the whole stretch, in time order."""
        return _runs(self.all_fix)


@dataclass(frozen=True)
class TimeOfDay:
    """The forecast's per-epoch series under one fix rule (see :func:`time_of_day`)."""

    result: ForecastResult
    constellations: tuple[str, ...]
    fix: np.ndarray  # (n, e) bool
    min_satellites: int
    max_pdop: float

    def at_sample(self, index: int) -> SampleSeries:
        """Usable satellites per constellation, PDOP and fix at sample ``index`` (clamped)."""
        r = self.result
        i = int(np.clip(index, 0, r.n_samples - 1))
        by = r.usable_by_constellation
        usable = (np.stack([np.asarray(by[c][i], dtype=np.int16) for c in self.constellations])
                  if self.constellations else np.zeros((0, r.n_epochs), np.int16))
        return SampleSeries(float(r.chainage_m[i]), r.times_utc, self.constellations, usable,
                            np.asarray(r.pdop[i], dtype=np.float64), self.fix[i], self.min_satellites, self.max_pdop)

    def over_segment(self, start_m: float, end_m: float) -> SegmentSeries:
        """The share of ``[start_m, end_m]`` with a fix at each epoch (the nearest sample's when
        no sample falls inside)."""
        r = self.result
        inside = samples_inside(r.chainage_m, start_m, end_m)
        weight = r.sample_length_m[inside]
        if weight.sum() <= 0:
            weight = np.ones_like(weight)
        share = (weight @ self.fix[inside].astype(np.float64)) / weight.sum()
        return SegmentSeries(float(start_m), float(end_m), r.times_utc, share, int(inside.sum()))


def time_of_day(result: ForecastResult, min_satellites: int, max_pdop: float) -> TimeOfDay:
    """The per-epoch series of ``result`` with a fix meaning ``min_satellites`` usable and PDOP <= ``max_pdop``.

    The stacked constellations are the forecast's selected ones that have satellites, in the
    order of its settings; their counts add up to ``result.usable``.
    """
    selected = [str(c) for c in result.settings.get("constellations", [])]
    consts = tuple(c for c in selected if c in result.usable_by_constellation)
    fix = fix_mask(result.usable, result.pdop, int(min_satellites), float(max_pdop))
    return TimeOfDay(result, consts, fix, int(min_satellites), float(max_pdop))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[first, stop)`` index runs where ``mask`` holds."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    return [(int(a), int(b)) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]


def window_text(times_utc: np.ndarray, first: int, stop: int) -> str:
    """``"10:05-11:40 UTC (1 h 35 min)"`` for epochs ``[first, stop)``; the date when it is not the window's first."""
    if stop <= first:
        return "none"
    t0, t1 = times_utc[first], times_utc[stop - 1]
    day0 = times_utc[0].astype("datetime64[D]")

    def hm(t) -> str:
        s = str(t.astype("datetime64[m]"))
        return s[11:16] if t.astype("datetime64[D]") == day0 else f"{s[5:10]} {s[11:16]}"

    minutes = int((t1 - t0) / np.timedelta64(1, "m"))
    span = f"{minutes // 60} h {minutes % 60:02d} min" if minutes >= 60 else f"{minutes} min"
    return f"{hm(t0)}-{hm(t1)} UTC ({span})" if stop - first > 1 else f"{hm(t0)} UTC (one epoch)"
