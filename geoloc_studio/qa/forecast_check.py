"""Forecast against reality: each recorded drive's own fix quality along the route against what
the forecast predicted for that place, at the forecast epoch nearest the drive's own time.

Every fix is put on the route (chainage interpolated in time between good fixes, as frames
are) and on the forecast sample nearest to it; a sample the drive passed is "drive bad" when
enough of its fixes are bad by :meth:`QaConfig.bad_rule`. The forecast has three states there,
as it has for the segments: "denied" when it gives no fix at that epoch (what the DSM shows
already blocks it; hidden obstructions could only make it worse), "unknown" when it gives a fix
but rays leave a partial DSM where something could hide, "GNSS" otherwise. Unknown samples are
their own row of the confusion table and are left out of the agreement: the forecast made no
claim there.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from geoloc_studio.qa.config import QaConfig
from geoloc_studio.qa.coverage import runs
from geoloc_studio.qa.drivefixes import DriveFixes
from geoloc_studio.qa.reloc import nearest_index


@dataclass
class Stretch:
    """A piece of the mode layer: a segment, or the GNSS stretch between two."""

    id: str
    start_m: float
    end_m: float
    mode: str  # visual | gnss


@dataclass
class DriveComparison:
    drive: str
    status: str  # "compared", "outside-window", "no-fixes", "unreadable"
    message: str = ""
    start_utc: str | None = None
    fixes: int = 0
    fixes_compared: int = 0
    epochs_utc: list[str] = field(default_factory=list)
    max_epoch_offset_s: float | None = None
    bad_fixes: dict = field(default_factory=dict)  # no_fix, sigma, jump, any
    confusion: dict = field(default_factory=dict)  # samples: forecast_{denied,unknown,gnss} x drive_{bad,good}
    confusion_fixes: dict = field(default_factory=dict)  # the same, counting fixes
    samples_compared: int = 0
    samples_unknown: int = 0  # of samples_compared: forecast unknown, outside the agreement
    agreement: float | None = None  # over the samples the forecast called denied or GNSS
    stretches: list[dict] = field(default_factory=list)
    missed: list[dict] = field(default_factory=list)  # forecast GNSS, drive bad, outside every visual segment
    strip: dict = field(default_factory=dict, repr=False)  # per sample: chainage_m, forecast_{denied,unknown}, drive_bad

    def to_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != "strip"}
        d["samples"] = {k: np.asarray(v).tolist() for k, v in self.strip.items()}
        return d


def mode_stretches(segments, route_length_m: float) -> list[Stretch]:
    """The project's segments in chainage order with the GNSS stretches between them."""
    out, at = [], 0.0
    for s in sorted(segments, key=lambda s: s.start_m):
        if s.start_m > at + 1e-6:
            out.append(Stretch(f"gnss {at:.0f}-{s.start_m:.0f} m", at, float(s.start_m), "gnss"))
        out.append(Stretch(s.id, float(s.start_m), float(s.end_m), s.mode))
        at = max(at, float(s.end_m))
    if route_length_m > at + 1e-6:
        out.append(Stretch(f"gnss {at:.0f}-{route_length_m:.0f} m", at, float(route_length_m), "gnss"))
    return out


def _confusion(fd: np.ndarray, fu: np.ndarray, db: np.ndarray) -> dict:
    """Forecast denied / unknown / GNSS (``fd``, ``fu`` disjoint) x drive bad / good."""
    fg = ~fd & ~fu
    return {row: {"drive_bad": int((m & db).sum()), "drive_good": int((m & ~db).sum())}
            for row, m in (("forecast_denied", fd), ("forecast_unknown", fu), ("forecast_gnss", fg))}


def _agreement(fd: np.ndarray, fu: np.ndarray, db: np.ndarray) -> float | None:
    known = ~fu
    return float((fd[known] == db[known]).mean()) if known.any() else None


def compare_drive(forecast, fixes: DriveFixes, stretches: list[Stretch], config: QaConfig) -> DriveComparison:
    """Compare one drive with the forecast (see the module docstring)."""
    from geoloc_studio.forecast.visibility import fix_mask

    out = DriveComparison(fixes.name, "compared", start_utc=fixes.start_utc, fixes=len(fixes.stamp_s))
    if not len(fixes.stamp_s):
        out.status, out.message = "no-fixes", "the drive has no GNSS messages"
        return out
    times_s = forecast.times_utc.astype("datetime64[s]").astype(np.int64).astype(float)
    step_s = float(forecast.settings.get("step_s", np.median(np.diff(times_s)) if len(times_s) > 1 else 0.0))
    in_window = (fixes.stamp_s >= times_s[0] - step_s / 2) & (fixes.stamp_s <= times_s[-1] + step_s / 2)
    on_route = np.isfinite(fixes.chainage_m) & (~fixes.positioned | (fixes.off_route_m <= config.max_off_route_m))
    use = in_window & on_route
    if not in_window.any():
        out.status = "outside-window"
        out.message = (f"the drive ({_utc(fixes.stamp_s[0])} .. {_utc(fixes.stamp_s[-1])}) lies outside the forecast "
                       f"window ({_utc(times_s[0])} .. {_utc(times_s[-1])}): not compared")
        return out
    if not use.any():
        out.status, out.message = "no-fixes", "no fix of the drive could be placed on the route"
        return out
    reasons = fixes.bad_reasons(config)
    bad_fix = (reasons["no_fix"] | reasons["sigma"] | reasons["jump"])[use]
    out.bad_fixes = {k: int(v[use].sum()) for k, v in reasons.items()} | {"any": int(bad_fix.sum())}
    out.fixes_compared = int(use.sum())
    sample = nearest_index(forecast.chainage_m, fixes.chainage_m[use])
    epoch = nearest_index(times_s, fixes.stamp_s[use])
    out.epochs_utc = [_utc(times_s[e]) for e in np.unique(epoch)]
    out.max_epoch_offset_s = float(np.max(np.abs(times_s[epoch] - fixes.stamp_s[use])))
    settings = forecast.settings
    has_fix = fix_mask(forecast.usable[sample, epoch], forecast.pdop[sample, epoch],
                       int(settings.get("min_satellites", 4)), float(settings.get("max_pdop", 6.0)))
    fd_fix = ~has_fix
    fu_fix = has_fix & forecast.unknown[sample]
    out.confusion_fixes = _confusion(fd_fix, fu_fix, bad_fix)

    n = forecast.n_samples
    count = np.bincount(sample, minlength=n)
    seen = count > 0
    bad_share = np.bincount(sample, weights=bad_fix, minlength=n)[seen] / count[seen]
    denied_share = np.bincount(sample, weights=fd_fix, minlength=n)[seen] / count[seen]
    db = bad_share >= config.min_bad_share
    fd = denied_share >= 0.5
    fu = ~fd & forecast.unknown[seen]
    ch = forecast.chainage_m[seen]
    out.samples_compared = int(seen.sum())
    out.samples_unknown = int(fu.sum())
    out.confusion = _confusion(fd, fu, db)
    out.agreement = _agreement(fd, fu, db)
    out.strip = {"chainage_m": np.round(ch, 2), "forecast_denied": fd, "forecast_unknown": fu, "drive_bad": db,
                 "bad_share": np.round(bad_share, 3)}
    for st in stretches:
        inside = (ch >= st.start_m) & (ch <= st.end_m)
        k = int(inside.sum())
        out.stretches.append({
            "id": st.id, "mode": st.mode, "start_m": st.start_m, "end_m": st.end_m, "samples": k,
            "agreement": _agreement(fd[inside], fu[inside], db[inside]) if k else None,
            "forecast_denied_share": float(fd[inside].mean()) if k else None,
            "forecast_unknown_share": float(fu[inside].mean()) if k else None,
            "drive_bad_share": float(db[inside].mean()) if k else None})
    visual = [st for st in stretches if st.mode == "visual"]
    in_visual = np.zeros(len(ch), bool)
    for st in visual:
        in_visual |= (ch >= st.start_m) & (ch <= st.end_m)
    spacing = float(np.median(np.diff(forecast.chainage_m))) if n > 1 else 0.0
    idx = np.flatnonzero(seen)
    for a, b in runs(~fd & ~fu & db & ~in_visual):
        # runs of samples the drive passed: a hole in the drive's coverage splits a run
        for lo, hi in _contiguous(idx[a:b + 1]):
            out.missed.append({"start_m": float(forecast.chainage_m[lo]), "end_m": float(forecast.chainage_m[hi]),
                               "samples": int(hi - lo + 1), "length_m": float(forecast.chainage_m[hi]
                                                                             - forecast.chainage_m[lo] + spacing)})
    return out


def _contiguous(sample_idx: np.ndarray) -> list[tuple[int, int]]:
    breaks = np.flatnonzero(np.diff(sample_idx) > 1)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [len(sample_idx) - 1]])
    return [(int(sample_idx[a]), int(sample_idx[b])) for a, b in zip(starts, ends)]


def _utc(t_s: float) -> str:
    return str(np.datetime64(int(round(t_s)), "s")) + "Z"
