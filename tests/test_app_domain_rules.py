"""The rules the app shows come from the domain: one definition of a fix, of a sample's mode,
of where a new segment goes and of a segment's worst availability."""

from __future__ import annotations

import numpy as np
import pytest

from app_fixtures import open_and_wait
from geoloc_studio.app.studio import GeolocApp
from geoloc_studio.forecast import load_cached
from geoloc_studio.forecast.segments import (
    MODE_GNSS,
    MODE_UNKNOWN,
    MODE_VISUAL,
    SegmentEditError,
    add_segment_at,
    mode_per_sample,
    samples_inside,
)
from geoloc_studio.forecast.visibility import fix_mask
from geoloc_studio.project import Project, Segment


def test_fix_mask_rule_and_edge_cases():
    usable = np.array([3, 4, 4, 9, 12])
    pdop = np.array([1.0, 6.0, 6.01, np.inf, np.nan], dtype=np.float32)
    np.testing.assert_array_equal(fix_mask(usable, pdop, 4, 6.0), [False, True, False, False, False])


def test_forecast_availability_is_the_share_of_fix_epochs(forecast_project):
    project = Project.load(forecast_project)
    f = load_cached(project)
    s = project.model.forecast
    np.testing.assert_allclose(f.availability, fix_mask(f.usable, f.pdop, s.min_satellites, s.max_pdop).mean(axis=1))


async def test_sky_time_bar_shows_the_domain_fix_mask(forecast_project):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(160, 50)) as pilot:
        await open_and_wait(pilot, checks=False)
        f = app.session.data.forecast
        mixed = np.flatnonzero((f.availability > 0) & (f.availability < 1))
        i = int(mixed[0]) if mixed.size else int(np.argmin(f.availability))  # epochs with and without a fix
        app.move_cursor(i)
        await pilot.press("3")  # the Sky tab redraws when shown
        scrubber = app.main.query_one("#scrubber")
        expected = fix_mask(f.usable[i], f.pdop[i], app.session.settings.min_satellites, app.session.settings.max_pdop)
        np.testing.assert_array_equal(scrubber.fix, expected)
        assert expected.mean() == pytest.approx(f.availability[i])


def _seg(i, a, b, mode="visual"):
    return Segment(id=f"seg-{i:03d}", start_m=a, end_m=b, mode=mode)


def test_mode_per_sample():
    ch = np.arange(0.0, 100.0, 10.0)
    segs = [_seg(1, 20, 40), _seg(2, 60, 70, "gnss")]
    none = mode_per_sample(ch, segs)
    assert list(none) == [MODE_UNKNOWN] * 2 + [MODE_VISUAL] * 3 + [MODE_UNKNOWN] + [MODE_GNSS] * 2 + [MODE_UNKNOWN] * 2
    unknown = np.zeros(ch.size, bool)
    unknown[9] = True
    forecast = mode_per_sample(ch, segs, unknown)
    assert list(forecast) == [MODE_GNSS] * 2 + [MODE_VISUAL] * 3 + [MODE_GNSS] * 4 + [MODE_UNKNOWN]


def test_add_segment_at_fits_between_neighbours():
    segs = [_seg(1, 100, 200), _seg(2, 215, 300)]
    new, new_id = add_segment_at(segs, 205.0, 40.0, 1000.0)
    added = next(s for s in new if s.id == new_id)
    assert (added.start_m, added.end_m, added.source) == (200.0, 215.0, "manual")
    new, new_id = add_segment_at(segs, 10.0, 40.0, 1000.0)
    assert next(s for s in new if s.id == new_id).start_m == 0.0
    with pytest.raises(SegmentEditError, match="inside seg-001"):
        add_segment_at(segs, 150.0, 40.0, 1000.0)
    with pytest.raises(SegmentEditError, match="no room"):
        add_segment_at([_seg(1, 0, 100), _seg(2, 100.5, 200)], 100.2, 40.0, 1000.0)


def test_samples_inside_and_worst_availability(forecast_project):
    ch = np.array([0.0, 25.0, 50.0])
    assert list(samples_inside(ch, 20.0, 60.0)) == [False, True, True]
    assert list(samples_inside(ch, 30.0, 40.0)) == [False, True, False]  # none inside: the nearest
    f = load_cached(Project.load(forecast_project))
    seg = f.segments[0]
    inside = (f.chainage_m >= seg.start_m) & (f.chainage_m <= seg.end_m)
    assert f.worst_availability(seg.start_m, seg.end_m) == pytest.approx(f.availability[inside].min())
    assert f.worst_availability(seg.start_m, seg.end_m) == pytest.approx(seg.availability)
