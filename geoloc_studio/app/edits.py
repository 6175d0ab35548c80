"""The app's edit commands expressed with the pure segment functions of the forecast package."""

from __future__ import annotations

from geoloc_studio.forecast import segments as seg_ops

# A segment added at the cursor spans this much route when its neighbours leave room.
DEFAULT_NEW_LENGTH_M = 40.0


def add_at(segments: list, cursor_m: float, settings, route_length_m: float) -> tuple[list, str]:
    """A manual visual segment centred on the cursor, shrunk to fit between its neighbours."""
    length = max(DEFAULT_NEW_LENGTH_M, float(settings.min_segment_length_m))
    return seg_ops.add_segment_at(segments, cursor_m, length, route_length_m)


def split_at(segments: list, seg_id: str, at_m: float) -> tuple[list, str]:
    new = seg_ops.split_segment(segments, seg_id, round(at_m, 1))
    old_ids = {s.id for s in segments}
    return new, next(s.id for s in new if s.id not in old_ids)


def merge_next(segments: list, seg_id: str) -> tuple[list, str]:
    ordered = sorted(segments, key=lambda s: s.start_m)
    i = [s.id for s in ordered].index(seg_id)
    if i + 1 >= len(ordered):
        raise seg_ops.SegmentEditError(f"{seg_id} is the last segment: there is no next one to merge with")
    other = ordered[i + 1].id
    return seg_ops.merge_segments(segments, seg_id, other), other


def move_end(segments: list, seg_id: str, which: str, to_m: float) -> list:
    return seg_ops.move_segment_end(segments, seg_id, which, round(to_m, 1))


def delete(segments: list, seg_id: str) -> list:
    return seg_ops.delete_segment(segments, seg_id)


def set_mode(segments: list, seg_id: str, mode: str) -> list:
    return seg_ops.set_mode(segments, seg_id, mode)


def set_note(segments: list, seg_id: str, note: str) -> list:
    return seg_ops.set_note(segments, seg_id, note)


def segments_from_result(result, existing: list) -> tuple[list, list]:
    """The forecast's proposals merged with the existing segments (manual ones always kept)."""
    return seg_ops.update_auto_segments(existing, result.segments)
