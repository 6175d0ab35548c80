"""The forecast against time (forecast.timeofday) on a real small forecast of the sample's city."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from geoloc_studio.forecast import load_cached
from geoloc_studio.forecast.timeofday import time_of_day, window_text
from geoloc_studio.project import Project


@pytest.fixture(scope="module")
def result(forecasted_base):
    f = load_cached(Project.load(forecasted_base))
    assert f is not None
    return f


def test_the_stack_adds_up_to_the_usable_count_and_the_fix_share_is_the_availability(result):
    s = result.settings
    tod = time_of_day(result, s["min_satellites"], s["max_pdop"])
    assert tod.constellations == ("gps", "galileo", "glonass", "beidou")  # the sample's, in settings order
    for i in (0, result.n_samples // 2, result.n_samples - 1):
        series = tod.at_sample(i)
        assert series.usable.shape == (4, result.n_epochs)
        np.testing.assert_array_equal(series.total, result.usable[i])
        np.testing.assert_array_equal(series.pdop, result.pdop[i])
        # Under the forecast's own rule the share of epochs with a fix is its availability.
        assert series.fix_share == pytest.approx(float(result.availability[i]))
    assert tod.at_sample(10_000).chainage_m == float(result.chainage_m[-1])  # clamped


def test_a_stricter_rule_gives_fewer_fixes(result):
    s = result.settings
    loose = time_of_day(result, s["min_satellites"], s["max_pdop"])
    strict = time_of_day(result, 12, 2.0)
    assert strict.fix.sum() < loose.fix.sum()
    assert not (strict.fix & ~loose.fix).any()  # stricter never adds a fix


def test_only_selected_constellations_are_stacked(result):
    gps_only = dataclasses.replace(result, settings={**result.settings, "constellations": ["gps", "qzss"]})
    tod = time_of_day(gps_only, 4, 6.0)
    assert tod.constellations == ("gps",)  # qzss selected but absent: no empty band


def _with_fix(result, fix_rows: np.ndarray):
    """``result`` whose usable/PDOP make exactly ``fix_rows`` (n, e) a fix under 4 / 6.0."""
    usable = np.where(fix_rows, 8, 2).astype(np.int16)
    pdop = np.where(fix_rows, 2.0, np.inf).astype(np.float32)
    return dataclasses.replace(result, usable=usable, pdop=pdop)


def test_segment_share_is_length_weighted_and_the_best_window_is_the_longest_full_run(result):
    n, e = result.n_samples, result.n_epochs
    ch = result.chainage_m
    start_m, end_m = float(ch[10]), float(ch[19])  # ten samples, 25 m apart: equal weights
    fix = np.ones((n, e), bool)
    fix[10:15, 0:3] = False  # half the stretch without a fix in epochs 0-2
    fix[10, 5] = False  # one sample out in epoch 5
    fix[10:20, 8] = False  # the whole stretch out in epoch 8
    seg = time_of_day(_with_fix(result, fix), 4, 6.0).over_segment(start_m, end_m)
    assert seg.n_samples == 10
    np.testing.assert_allclose(seg.share_fix[[0, 3, 5, 8, 9]], [0.5, 1.0, 0.9, 0.0, 1.0])
    assert seg.open_windows() == [(3, 5), (6, 8), (9, e)]
    assert seg.best_window() == (9, e)  # the longest run with the whole stretch open


def test_a_never_open_segment_gets_its_best_partial_window(result):
    n, e = result.n_samples, result.n_epochs
    fix = np.zeros((n, e), bool)
    fix[20:23, 4:7] = True  # 3 of 6 samples, epochs 4-6
    fix[20, 10] = True
    seg = time_of_day(_with_fix(result, fix), 4, 6.0).over_segment(float(result.chainage_m[20]), float(result.chainage_m[25]))
    assert seg.open_windows() == []
    assert seg.best_window() == (4, 7)
    assert seg.share_fix[5] == pytest.approx(0.5)


def test_a_stretch_between_samples_uses_the_nearest_one(result):
    ch = result.chainage_m
    mid = float(ch[30] + ch[31]) / 2
    seg = time_of_day(result, 4, 6.0).over_segment(mid - 1, mid + 1)
    assert seg.n_samples == 1


def test_window_text_names_the_times_and_the_length(result):
    t = result.times_utc  # every 30 min from 06:00 on 2022-02-04
    assert window_text(t, 2, 5) == "07:00-08:00 UTC (1 h 00 min)"
    assert window_text(t, 1, 2) == "06:30 UTC (one epoch)"
    assert window_text(t, 3, 3) == "none"
    day2 = np.array(["2022-02-04T23:00", "2022-02-05T01:30"], dtype="datetime64[s]")
    assert window_text(day2, 0, 2) == "23:00-02-05 01:30 UTC (2 h 30 min)"
