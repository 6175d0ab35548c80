"""Three-way merge of project documents: what this process changed and what another process
saved meanwhile, both relative to what was read.

Lists whose rows have an identity (drives by ``name``, segments by ``id``, map builds by
``(segment_id, drive)``) merge row by row, so a drive added by ``drive add`` survives a
``forecast`` that rewrote the segments at the same time. Anything else changed on both sides
to different values is a conflict, reported by its key path.
"""

from __future__ import annotations

from typing import Any

_MISSING = object()


def _row_key(row: Any) -> Any:
    if not isinstance(row, dict):
        return None
    if "segment_id" in row and "drive" in row:
        return ("build", row["segment_id"], row["drive"])
    if "id" in row:
        return ("id", row["id"])
    if "name" in row and "path" in row:
        return ("name", row["name"])
    return None


def _keyed(rows: Any) -> dict | None:
    """Rows by identity, or None when the list is not a list of identified rows."""
    if not isinstance(rows, list) or not all(_row_key(r) is not None for r in rows):
        return None
    out = {}
    for r in rows:
        key = _row_key(r)
        if key in out:
            return None
        out[key] = r
    return out


def _label(path: str, key: Any) -> str:
    return f"{path}[{key[-1] if len(key) == 2 else '/'.join(key[1:])}]"


def merge3(base: Any, ours: Any, theirs: Any, path: str = "") -> tuple[Any, list[str], list[str]]:
    """``(merged, conflicts, taken)``: conflicts and taken-from-theirs are key paths."""
    if _same(ours, theirs):
        return ours, [], []
    if _same(ours, base):
        return theirs, [], [path or "(whole file)"]
    if _same(theirs, base):
        return ours, [], []
    if isinstance(ours, dict) and isinstance(theirs, dict):
        b = base if isinstance(base, dict) else {}
        merged, conflicts, taken = {}, [], []
        for key in list(dict.fromkeys([*theirs, *ours])):
            sub = f"{path}.{key}" if path else str(key)
            value, c, t = merge3(b.get(key, _MISSING), ours.get(key, _MISSING), theirs.get(key, _MISSING), sub)
            conflicts += c
            taken += t
            if value is not _MISSING:
                merged[key] = value
        return merged, conflicts, taken
    # an absent list is an empty one (the file leaves empty lists out)
    if any(isinstance(v, list) for v in (ours, theirs)):
        base, ours, theirs = ([] if v is _MISSING else v for v in (base, ours, theirs))
    kb, ko, kt = _keyed(base), _keyed(ours), _keyed(theirs)
    if ko is not None and kt is not None and kb is not None:
        merged_rows, conflicts, taken = [], [], []
        for key in list(dict.fromkeys([*kt, *ko])):
            value, c, t = merge3(kb.get(key, _MISSING), ko.get(key, _MISSING), kt.get(key, _MISSING),
                                 _label(path, key))
            conflicts += c
            taken += t
            if value is not _MISSING:
                merged_rows.append(value)
        # rows keep the order they have on our side, then the ones only the other side has
        order = {k: i for i, k in enumerate(ko)}
        merged_rows.sort(key=lambda r: order.get(_row_key(r), len(order)))
        return merged_rows, conflicts, taken
    return ours, [path or "(whole file)"], []


def _same(a: Any, b: Any) -> bool:
    return a is b or (a is not _MISSING and b is not _MISSING and a == b)
