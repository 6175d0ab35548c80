"""Predicted map storage: the paper's rate, and the project's own packs once built."""

from __future__ import annotations

import pytest

from geoloc_studio.forecast.segments import (
    COMPACT_PACK_BYTES_PER_M,
    PAPER_BYTES_PER_M,
    measured_pack_bytes_per_m,
    predicted_storage_bytes,
)
from geoloc_studio.project import MapBuild


def test_paper_rate_is_30_mb_per_100_m():
    assert predicted_storage_bytes(300.0) == pytest.approx(90e6)  # paper 1: 300 m denied
    assert predicted_storage_bytes(100.0, COMPACT_PACK_BYTES_PER_M) == pytest.approx(0.15e6)
    assert pytest.approx(200.0) == PAPER_BYTES_PER_M / COMPACT_PACK_BYTES_PER_M


def test_measured_rate_uses_only_finished_builds():
    builds = [
        MapBuild(segment_id="seg-001", drive="mapping", status="done", stats={"bytes_per_100m": 400000.0}),
        MapBuild(segment_id="seg-002", drive="mapping", status="done", stats={"bytes_per_100m": 480000}),
        MapBuild(segment_id="seg-003", drive="mapping", status="failed", stats={"bytes_per_100m": 9e9}),
        MapBuild(segment_id="seg-004", drive="mapping", status="done"),
    ]
    assert measured_pack_bytes_per_m(builds) == pytest.approx(4400.0)
    assert measured_pack_bytes_per_m(builds[2:]) is None


def test_measured_rate_is_per_metre_of_segment():
    """It multiplies segment lengths: a pack's rate per metre of segment, not of its (longer) mapped
    length; a row from before that rate was kept gives the mapped one."""
    builds = [
        MapBuild(segment_id="seg-001", drive="mapping", status="done",
                 stats={"bytes_per_100m": 105000.0, "bytes_per_100m_segment": 133000.0}),
        MapBuild(segment_id="seg-002", drive="mapping", status="done", stats={"bytes_per_100m": 120000.0}),
    ]
    assert measured_pack_bytes_per_m(builds[:1]) == pytest.approx(1330.0)
    assert measured_pack_bytes_per_m(builds) == pytest.approx((1330.0 + 1200.0) / 2)


def test_measured_rate_ignores_hand_edited_nonsense():
    # The stats live in project.toml: a rate of 0, nan, -1 or a string is no measurement.
    odd = [MapBuild(segment_id=f"seg-00{k}", drive="mapping", status="done", stats={"bytes_per_100m_segment": v})
           for k, v in enumerate([0.0, float("nan"), -1.0, "120000"], start=1)]
    assert measured_pack_bytes_per_m(odd) is None
    good = MapBuild(segment_id="seg-009", drive="mapping", status="done", stats={"bytes_per_100m_segment": 120000.0})
    assert measured_pack_bytes_per_m([*odd, good]) == pytest.approx(1200.0)
