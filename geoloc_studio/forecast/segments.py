"""Denied segments: proposed from the forecast, edited by hand, reconciled on re-forecast.

Every editing function is pure: it takes the project's list of ``Segment`` models and returns
a NEW sorted list (so undo is a stack of snapshots). Manual edits set ``source='manual'``. Ids
are ``seg-001``, ``seg-002``, ... never reused within a list.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

from geoloc_studio.errors import GeolocError
from geoloc_studio.project.model import Segment

if TYPE_CHECKING:
    import numpy as np

_ID = re.compile(r"^seg-(\d+)$")

#: Bytes of visual map per metre of route: paper 1 stores ~30 MB of geotagged features per 100 m.
PAPER_BYTES_PER_M = 30e6 / 100.0
#: Map-pack size budget per metre of segment: the default pack's target (issue 13 item 5, the second
#: paper's 0.15 MB per 100 m; five test streets measured 0.116-0.144, docs/mapping.md). Used until
#: the project has built packs of its own.
COMPACT_PACK_BYTES_PER_M = 0.15e6 / 100.0


class SegmentEditError(GeolocError):
    """A segment edit that cannot be applied (unknown id, empty or overlapping result)."""


@dataclass(frozen=True)
class Disagreement:
    """Where a kept manual segment and the new forecast disagree."""

    segment_id: str
    start_m: float
    end_m: float
    message: str


# -- proposing segments from the forecast ----------------------------------------------------


def _runs(flags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the first and of the last sample of every run of consecutive true ``flags``."""
    import numpy as np

    edges = np.diff(np.r_[0, np.asarray(flags, dtype=np.int8), 0])
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1


def chainage_runs(chainage_m: np.ndarray, flags: np.ndarray, shown: int = 4) -> str:
    """Where ``flags`` holds along the route, for a message: "at 250, 275 m" or "185-190, 235 m",
    the first ``shown`` runs of flagged samples and how many more."""
    first, last = _runs(flags)
    runs = [f"{chainage_m[i]:.0f}" if i == j else f"{chainage_m[i]:.0f}-{chainage_m[j]:.0f}"
            for i, j in zip(first[:shown], last[:shown])]
    more = f" and {first.size - shown} more places" if first.size > shown else ""
    return f"at {', '.join(runs)} m{more}"


def denied_intervals(chainage_m: np.ndarray, denied: np.ndarray, route_length_m: float, min_length_m: float = 20.0,
                     merge_gap_m: float = 30.0, margin_m: float = 20.0) -> list[tuple[float, float]]:
    """Intervals ``(start_m, end_m)`` of the route to map visually.

    Runs of denied samples (each sample stands for half a spacing either side) are merged
    when the gap between them is shorter than ``merge_gap_m``; runs shorter than
    ``min_length_m`` are dropped; then ``margin_m`` is added at both ends (clamped to the
    route), and intervals the margins made overlap are merged.
    """
    import numpy as np

    chainage_m = np.asarray(chainage_m, dtype=float)
    denied = np.asarray(denied, dtype=bool)
    if not denied.any():
        return []
    half = float(np.median(np.diff(chainage_m))) / 2.0 if chainage_m.size > 1 else route_length_m / 2.0
    first, last = _runs(denied)
    runs = [[max(0.0, chainage_m[i] - half), min(route_length_m, chainage_m[j] + half)] for i, j in zip(first, last)]
    merged = [runs[0]]
    for start, end in runs[1:]:
        if start - merged[-1][1] < merge_gap_m:
            merged[-1][1] = end
        else:
            merged.append([start, end])
    kept = [(s, e) for s, e in merged if e - s >= min_length_m]
    out: list[list[float]] = []
    for s, e in kept:
        s, e = max(0.0, s - margin_m), min(route_length_m, e + margin_m)
        if out and s <= out[-1][1]:
            out[-1][1] = max(out[-1][1], e)
        else:
            out.append([s, e])
    return [(round(float(s), 2), round(float(e), 2)) for s, e in out]


def _number(seg_id: str) -> int:
    m = _ID.match(seg_id)
    return int(m.group(1)) if m else 0


def next_id(segments, taken: set[str] | None = None) -> str:
    """The next free ``seg-NNN`` id after the highest in use."""
    used = {s.id for s in segments} | (taken or set())
    return f"seg-{max((_number(i) for i in used), default=0) + 1:03d}"


def assign_ids(intervals: list[tuple[float, float]], previous) -> list[str]:
    """Ids for new auto intervals: an interval overlapping a previous auto segment keeps its id
    (largest overlap wins, each id used once); others get fresh ids after every id in use."""
    prev_auto = [s for s in previous if s.source == "auto"]
    ids: list[str | None] = [None] * len(intervals)
    pairs = []
    for i, (s, e) in enumerate(intervals):
        for p in prev_auto:
            overlap = min(e, p.end_m) - max(s, p.start_m)
            if overlap > 0:
                pairs.append((overlap, i, p.id))
    used: set[str] = set()
    for _, i, pid in sorted(pairs, reverse=True):
        if ids[i] is None and pid not in used:
            ids[i] = pid
            used.add(pid)
    taken = {s.id for s in previous} | used
    for i in range(len(ids)):
        if ids[i] is None:
            ids[i] = next_id([], taken)
            taken.add(ids[i])
    return ids  # type: ignore[return-value]


def _subtract(interval: tuple[float, float], holes: list[tuple[float, float]]) -> list[tuple[float, float]]:
    pieces = [interval]
    for hs, he in holes:
        nxt = []
        for s, e in pieces:
            if he <= s or hs >= e:
                nxt.append((s, e))
                continue
            if s < hs:
                nxt.append((s, hs))
            if he < e:
                nxt.append((he, e))
        pieces = nxt
    return [(s, e) for s, e in pieces if e - s > 1e-6]


def update_auto_segments(existing: list[Segment], proposed) -> tuple[list[Segment], list[Disagreement]]:
    """Replace the auto segments by ``proposed`` ones and keep every manual segment.

    ``proposed`` items have ``start_m, end_m`` and optionally ``id, mode, note``. Where a
    proposed segment overlaps a manual one, the manual one wins (the proposal is clipped).
    Disagreements: a manual *visual* segment the forecast no longer finds denied anywhere,
    and a manual *gnss* segment the forecast finds denied (partly).
    """
    manual = [s for s in existing if s.source == "manual"]
    holes = [(m.start_m, m.end_m) for m in manual]
    intervals = [(float(p.start_m), float(p.end_m)) for p in proposed]
    disagreements = []
    for m in sorted(manual, key=lambda s: s.start_m):
        overlap = sum(max(0.0, min(e, m.end_m) - max(s, m.start_m)) for s, e in intervals)
        if m.mode == "visual" and overlap <= 0:
            disagreements.append(Disagreement(m.id, m.start_m, m.end_m,
                                              f"{m.id} is a manual visual segment but the forecast finds no denied "
                                              f"samples in {m.start_m:.0f}-{m.end_m:.0f} m"))
        elif m.mode == "gnss" and overlap > 0:
            disagreements.append(Disagreement(m.id, m.start_m, m.end_m,
                                              f"{m.id} is a manual gnss segment but the forecast finds {overlap:.0f} m "
                                              f"of it denied ({m.start_m:.0f}-{m.end_m:.0f} m)"))
    pieces = []
    for p in proposed:
        for s, e in _subtract((float(p.start_m), float(p.end_m)), holes):
            pieces.append((s, e, getattr(p, "mode", "visual") or "visual", getattr(p, "note", "") or ""))
    ids = assign_ids([(s, e) for s, e, _, _ in pieces], existing)
    auto = [Segment(id=i, start_m=s, end_m=e, mode=mode, source="auto", note=note)
            for i, (s, e, mode, note) in zip(ids, pieces)]
    return sorted(manual + auto, key=lambda s: s.start_m), disagreements


# -- manual editing --------------------------------------------------------------------------


def _find(segments, seg_id: str) -> int:
    for i, s in enumerate(segments):
        if s.id == seg_id:
            return i
    raise SegmentEditError(f"no segment with id {seg_id!r}")


def _checked(segments: list[Segment]) -> list[Segment]:
    ordered = sorted(segments, key=lambda s: s.start_m)
    for a, b in itertools.pairwise(ordered):
        if b.start_m < a.end_m - 1e-9:
            raise SegmentEditError(f"{a.id} ({a.start_m:g}-{a.end_m:g} m) and {b.id} ({b.start_m:g}-{b.end_m:g} m) would overlap")
    return ordered


def _manual(seg: Segment, **changes) -> Segment:
    data = seg.model_dump()
    data.update(changes, source="manual")
    if not data["end_m"] > data["start_m"]:
        raise SegmentEditError(f"{seg.id}: end ({data['end_m']:g} m) must be after start ({data['start_m']:g} m)")
    return Segment(**data)


def add_segment(segments, start_m: float, end_m: float, mode: str = "visual", note: str = "") -> list[Segment]:
    """Add a manual segment; it must not overlap existing ones."""
    if not end_m > start_m or start_m < 0:
        raise SegmentEditError(f"a segment needs 0 <= start < end (got {start_m:g}-{end_m:g} m)")
    new = Segment(id=next_id(segments), start_m=start_m, end_m=end_m, mode=mode, source="manual", note=note)
    return _checked([*segments, new])


def add_segment_at(segments, at_m: float, length_m: float, route_length_m: float) -> tuple[list[Segment], str]:
    """Add a manual visual segment of ``length_m`` centred on ``at_m``, shrunk to fit between its
    neighbours and the route ends. Returns the new list and the new segment's id."""
    lo, hi = 0.0, float(route_length_m)
    for s in segments:
        if s.start_m <= at_m <= s.end_m:
            raise SegmentEditError(f"{at_m:.0f} m is inside {s.id}: split it or move one of its ends")
        if s.end_m <= at_m:
            lo = max(lo, s.end_m)
        if s.start_m >= at_m:
            hi = min(hi, s.start_m)
    start = round(max(lo, at_m - length_m / 2), 1)
    end = round(min(hi, at_m + length_m / 2), 1)
    if end - start < 1.0:
        raise SegmentEditError(f"no room for a segment at {at_m:.0f} m")
    new_id = next_id(segments)
    return add_segment(segments, start, end), new_id


#: Localisation mode of a route sample, as :func:`mode_per_sample` codes it.
MODE_UNKNOWN, MODE_GNSS, MODE_VISUAL = 0, 1, 2


def mode_per_sample(chainage_m: np.ndarray, segments, unknown: np.ndarray | None = None) -> np.ndarray:
    """Mode code per route sample (int8): visual inside visual segments, GNSS elsewhere.

    ``unknown`` (per sample, from a forecast) marks samples where the DSM could not tell; they
    stay ``MODE_UNKNOWN`` outside segments. Without ``unknown`` (no forecast yet) every sample
    outside a segment is unknown. A GNSS-mode segment makes its samples GNSS.
    """
    import numpy as np  # here: the segment edits and the app's first screen need no numpy

    chainage_m = np.asarray(chainage_m)
    modes = np.full(chainage_m.shape, MODE_UNKNOWN, dtype=np.int8)
    if unknown is not None:
        modes[:] = MODE_GNSS
        modes[np.asarray(unknown, dtype=bool)] = MODE_UNKNOWN
    for s in segments:
        inside = (chainage_m >= s.start_m) & (chainage_m <= s.end_m)
        modes[inside] = MODE_VISUAL if s.mode == "visual" else MODE_GNSS
    return modes


def samples_inside(chainage_m: np.ndarray, start_m: float, end_m: float) -> np.ndarray:
    """Mask of the samples in [start_m, end_m]; the one nearest the middle when none falls inside."""
    import numpy as np

    chainage_m = np.asarray(chainage_m)
    inside = (chainage_m >= start_m) & (chainage_m <= end_m)
    if not inside.any() and chainage_m.size:
        inside[np.argmin(np.abs(chainage_m - (start_m + end_m) / 2))] = True
    return inside


def split_segment(segments, seg_id: str, at_m: float) -> list[Segment]:
    """Split a segment in two at ``at_m``; the second half gets a new id."""
    i = _find(segments, seg_id)
    seg = segments[i]
    if not seg.start_m < at_m < seg.end_m:
        raise SegmentEditError(f"{seg_id}: split point {at_m:g} m is not inside {seg.start_m:g}-{seg.end_m:g} m")
    first = _manual(seg, end_m=at_m)
    second = _manual(seg, id=next_id(segments), start_m=at_m)
    return _checked([*segments[:i], first, second, *segments[i + 1:]])


def merge_segments(segments, id_a: str, id_b: str) -> list[Segment]:
    """Merge two segments (and the gap between them) into the first; the mode of ``id_a`` wins."""
    ia, ib = _find(segments, id_a), _find(segments, id_b)
    a, b = segments[ia], segments[ib]
    start, end = min(a.start_m, b.start_m), max(a.end_m, b.end_m)
    between = [s for s in segments if s.id not in (id_a, id_b) and s.start_m < end and s.end_m > start]
    if between:
        raise SegmentEditError(f"cannot merge {id_a} and {id_b}: {between[0].id} lies between them")
    merged = _manual(a, start_m=start, end_m=end, note=" ".join(n for n in (a.note, b.note) if n))
    return _checked([s for s in segments if s.id not in (id_a, id_b)] + [merged])


def move_segment_end(segments, seg_id: str, which: str, to_m: float) -> list[Segment]:
    """Move the ``'start'`` or ``'end'`` of a segment to ``to_m`` (extend or shrink)."""
    if which not in ("start", "end"):
        raise SegmentEditError(f"which must be 'start' or 'end', not {which!r}")
    i = _find(segments, seg_id)
    if which == "start" and to_m < 0:
        raise SegmentEditError(f"{seg_id}: start cannot be before the route start (got {to_m:g} m)")
    moved = _manual(segments[i], **{f"{which}_m": float(to_m)})
    return _checked([*segments[:i], moved, *segments[i + 1:]])


def delete_segment(segments, seg_id: str) -> list[Segment]:
    """Remove a segment."""
    i = _find(segments, seg_id)
    return [*segments[:i], *segments[i + 1:]]


def set_mode(segments, seg_id: str, mode: str) -> list[Segment]:
    """Set a segment's localisation mode (``'gnss'`` or ``'visual'``)."""
    if mode not in ("gnss", "visual"):
        raise SegmentEditError(f"mode must be 'gnss' or 'visual', not {mode!r}")
    i = _find(segments, seg_id)
    return [*segments[:i], _manual(segments[i], mode=mode), *segments[i + 1:]]


def set_note(segments, seg_id: str, note: str) -> list[Segment]:
    """Set a segment's free-text note."""
    i = _find(segments, seg_id)
    return [*segments[:i], _manual(segments[i], note=note), *segments[i + 1:]]


def measured_pack_bytes_per_m(map_builds) -> float | None:
    """Mean bytes per metre of segment of the project's finished map packs, or None before the first
    one. Per metre of segment, since it is multiplied by segment lengths: a pack also covers its
    margins, so per metre of mapped length it is smaller (0.105 against 0.133 MB per 100 m on the
    sample's seg-002). Rows from before the segment's rate was kept give their mapped-length rate.
    The stats are the project file's, which a person may edit: only a positive finite number counts
    (a 0 or ``nan`` there predicted 0 MB or nan MB)."""
    import math

    rates = []
    for b in map_builds:
        rate = b.stats.get("bytes_per_100m_segment", b.stats.get("bytes_per_100m"))
        if b.status == "done" and isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0:
            rates.append(float(rate) / 100.0)
    return sum(rates) / len(rates) if rates else None


def predicted_storage_bytes(denied_length_m: float, bytes_per_m: float = PAPER_BYTES_PER_M) -> float:
    """Visual-map storage for ``denied_length_m`` of route (paper 1's ~30 MB per 100 m by default)."""
    return float(denied_length_m) * float(bytes_per_m)


def find_segment(segments, text: str) -> Segment | None:
    """The segment ``text`` names: its id in any case, or ``seg-7`` / ``seg7`` for ``seg-007``; None if none."""
    key = str(text).strip().lower()
    by_id = {s.id.lower(): s for s in segments}
    if key in by_id:
        return by_id[key]
    m = re.fullmatch(r"seg-?0*(\d+)", key)
    if m is None:
        return None
    return next((s for s in segments if (n := _ID.match(s.id)) and int(n.group(1)) == int(m.group(1))), None)


def search_notes(segments, query: str) -> list[Segment]:
    """The segments whose note (or id) contains ``query``, any case, in chainage order."""
    q = str(query).strip().casefold()
    if not q:
        return []
    return sorted((s for s in segments if q in s.note.casefold() or q in s.id.casefold()), key=lambda s: s.start_m)
