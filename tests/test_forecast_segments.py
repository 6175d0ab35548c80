import numpy as np
import pytest

from geoloc_studio.forecast.result import SegmentStats
from geoloc_studio.forecast.segments import (
    PAPER_BYTES_PER_M,
    SegmentEditError,
    add_segment,
    delete_segment,
    denied_intervals,
    merge_segments,
    move_segment_end,
    predicted_storage_bytes,
    set_mode,
    set_note,
    split_segment,
    update_auto_segments,
)
from geoloc_studio.project import Segment

CH = np.arange(0.0, 1001.0, 5.0)  # samples every 5 m on a 1000 m route


def denied_between(*ranges):
    d = np.zeros(CH.size, bool)
    for a, b in ranges:
        d |= (a <= CH) & (b >= CH)
    return d


def test_run_gets_half_a_spacing_and_the_margin():
    assert denied_intervals(CH, denied_between((100, 200)), 1000.0, 20.0, 30.0, 20.0) == [(77.5, 222.5)]


def test_min_length_drops_short_runs():
    d = denied_between((100, 110), (500, 600))  # 15 m and 105 m runs
    assert denied_intervals(CH, d, 1000.0, min_length_m=20.0, merge_gap_m=0.0, margin_m=0.0) == [(497.5, 602.5)]


def test_merge_gap_joins_runs_before_the_length_rule():
    d = denied_between((100, 110), (130, 140))  # gap 15 m (117.5 .. 127.5 -> 10 m between edges)
    assert denied_intervals(CH, d, 1000.0, 20.0, 30.0, 0.0) == [(97.5, 142.5)]
    assert denied_intervals(CH, d, 1000.0, 20.0, 5.0, 0.0) == []  # not merged: both too short


def test_margins_clamp_to_the_route_and_overlapping_margins_merge():
    d = denied_between((0, 50), (120, 200), (950, 1000))
    got = denied_intervals(CH, d, 1000.0, 20.0, 30.0, 40.0)
    assert got == [(0.0, 242.5), (907.5, 1000.0)]


def test_re_forecast_keeps_manual_segments_and_stable_ids():
    existing = [
        Segment(id="seg-001", start_m=80, end_m=220, source="auto"),
        Segment(id="seg-002", start_m=300, end_m=400, mode="visual", source="manual", note="survey"),
        Segment(id="seg-003", start_m=600, end_m=700, source="auto"),
        Segment(id="seg-004", start_m=800, end_m=900, mode="gnss", source="manual"),
    ]
    proposed = [SegmentStats("x", 90, 230), SegmentStats("y", 350, 450), SegmentStats("z", 820, 860)]
    new, disagreements = update_auto_segments(existing, proposed)
    assert [(s.id, s.start_m, s.end_m, s.source) for s in new] == [
        ("seg-001", 90, 230, "auto"),  # overlaps the old seg-001: keeps its id
        ("seg-002", 300, 400, "manual"),  # manual kept untouched
        ("seg-005", 400, 450, "auto"),  # clipped by the manual segment, new id (seg-003 vanished)
        ("seg-004", 800, 900, "manual"),
    ]
    assert new[1].note == "survey"
    assert [d.segment_id for d in disagreements] == ["seg-004"]
    assert "40 m of it denied" in disagreements[0].message
    _, dis2 = update_auto_segments(existing, [])
    assert [d.segment_id for d in dis2] == ["seg-002"]


def test_editing_returns_new_lists_and_marks_manual():
    base = [Segment(id="seg-001", start_m=100, end_m=200), Segment(id="seg-002", start_m=300, end_m=400)]
    snapshot = [s.model_copy() for s in base]
    s1 = split_segment(base, "seg-001", 150)
    assert [(s.id, s.start_m, s.end_m, s.source) for s in s1] == [
        ("seg-001", 100, 150, "manual"), ("seg-003", 150, 200, "manual"), ("seg-002", 300, 400, "auto")]
    assert base == snapshot  # untouched: undo is a stack of snapshots
    s2 = merge_segments(s1, "seg-003", "seg-002")
    assert [(s.id, s.start_m, s.end_m) for s in s2] == [("seg-001", 100, 150), ("seg-003", 150, 400)]
    s3 = move_segment_end(s2, "seg-001", "start", 50)
    assert s3[0].start_m == 50
    s4 = add_segment(s3, 500, 560, mode="gnss")
    assert s4[-1].id == "seg-004" and s4[-1].source == "manual" and s4[-1].mode == "gnss"
    s5 = set_note(set_mode(s4, "seg-004", "visual"), "seg-004", "bridge")
    assert (s5[-1].mode, s5[-1].note) == ("visual", "bridge")
    s6 = delete_segment(s5, "seg-003")
    assert [s.id for s in s6] == ["seg-001", "seg-004"]
    assert add_segment(s6, 600, 700)[-1].id == "seg-005"  # ids never reused


def test_bad_edits_raise():
    base = [Segment(id="seg-001", start_m=100, end_m=200), Segment(id="seg-002", start_m=300, end_m=400)]
    with pytest.raises(SegmentEditError, match="would overlap"):
        add_segment(base, 150, 320)
    with pytest.raises(SegmentEditError, match="not inside"):
        split_segment(base, "seg-001", 250)
    with pytest.raises(SegmentEditError, match="no segment"):
        delete_segment(base, "seg-009")
    with pytest.raises(SegmentEditError, match="would overlap"):
        move_segment_end(base, "seg-001", "end", 350)
    with pytest.raises(SegmentEditError, match="must be after start"):
        move_segment_end(base, "seg-001", "end", 50)
    with pytest.raises(SegmentEditError, match="mode must be"):
        set_mode(base, "seg-001", "lidar")


def test_storage_uses_the_papers_figure():
    assert pytest.approx(300e3) == PAPER_BYTES_PER_M
    assert predicted_storage_bytes(300.0) == pytest.approx(90e6)  # paper 1: 300 m denied ~ 90 MB
