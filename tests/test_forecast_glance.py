"""The forecast's glance (issue 15 item 8): the Overview's numbers of a cached forecast in JSON
beside it, read at start without numpy; never shown for inputs other than the cache's own."""

from __future__ import annotations

import json

import pytest

from geoloc_studio.app.loader import glance_data as glance_at_start
from geoloc_studio.forecast import load_cached
from geoloc_studio.forecast.glance import GLANCE_FILE, glance_of, load_glance
from geoloc_studio.forecast.inputs import CACHE_FILE, inputs_hash
from geoloc_studio.project import Project


def test_the_glance_beside_the_cache_has_the_cache_s_numbers(forecast_project):
    project = Project.load(forecast_project)
    result = load_cached(project)
    glance = load_glance(forecast_project / "cache" / GLANCE_FILE, inputs_hash(project))
    assert glance is not None and glance == glance_of(result)
    assert (glance.n_samples, glance.n_epochs, glance.n_satellites) == (
        result.chainage_m.size, result.times_utc.size, result.sat_name.size)
    assert glance.last_chainage_m == pytest.approx(float(result.chainage_m[-1]))
    assert len(glance.glonass) == int((result.sat_constellation == "glonass").sum()) > 0
    assert [s.id for s in glance.segments] == [s.id for s in result.segments]
    assert glance.n_unknown == int((result.unknown & ~result.denied).sum())


def test_a_glance_is_never_read_for_other_inputs_than_its_own(forecast_project):
    project = Project.load(forecast_project)
    assert glance_at_start(project) is not None
    # A setting changed since the forecast: the project's inputs hash is another, so the glance
    # (and the cache, by the same key) no longer fits and the open reads nothing from it.
    toml = forecast_project / "project.toml"
    toml.write_text(toml.read_text().replace("antenna_height_m = 1.5", "antenna_height_m = 2.5"))
    changed = Project.load(forecast_project)
    assert glance_at_start(changed) is None and load_cached(changed) is None
    # An input file's bytes changed: the same.
    toml.write_text(toml.read_text().replace("antenna_height_m = 2.5", "antenna_height_m = 1.5"))
    assert glance_at_start(Project.load(forecast_project)) is not None
    route = forecast_project / "route.geojson"
    route.write_text(route.read_text() + "\n")
    assert glance_at_start(Project.load(forecast_project)) is None


def test_a_damaged_or_foreign_glance_is_not_read(forecast_project):
    project = Project.load(forecast_project)
    path = forecast_project / "cache" / GLANCE_FILE
    doc = json.loads(path.read_text())
    for damaged in ("{", json.dumps({**doc, "format_version": 99}), json.dumps({**doc, "n_samples": None} | {"x": 1}),
                    json.dumps([doc])):
        path.write_text(damaged)
        assert glance_at_start(project) is None


def test_a_save_that_fails_after_the_cache_leaves_no_glance_of_the_old_one(forecast_project, monkeypatch):
    from geoloc_studio.forecast import result as result_module

    project = Project.load(forecast_project)
    result = load_cached(project)
    glance = forecast_project / "cache" / GLANCE_FILE
    assert glance.exists()

    def crash(_result):
        raise RuntimeError("the machine went down here")

    monkeypatch.setattr(result_module, "glance_of", crash)
    result.inputs_hash = "another forecast"
    with pytest.raises(RuntimeError):
        result.save(forecast_project / "cache" / CACHE_FILE)
    # The new cache is there, the glance of the old one is not (it would have described the old
    # numbers under the old key): the next open reads the cache itself.
    assert not glance.exists()


async def test_a_cache_from_before_glances_gets_its_glance_at_the_first_open(forecast_project):
    from app_fixtures import open_and_wait
    from geoloc_studio.app.studio import GeolocApp

    glance = forecast_project / "cache" / GLANCE_FILE
    glance.unlink()
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(160, 50)) as pilot:
        await open_and_wait(pilot, checks=False)
        rows = dict(app.session.summary_rows())
    assert "13 epochs" in rows["forecast"]
    assert load_glance(glance, inputs_hash(Project.load(forecast_project))) == app.session.glance


async def test_a_stale_glance_is_not_shown_at_the_full_screen(forecast_project):
    from app_fixtures import wait_until
    from geoloc_studio.app.studio import GeolocApp

    # The route changed since the forecast: the glance (kept, with its old key) must not be drawn.
    route = forecast_project / "route.geojson"
    route.write_text(route.read_text() + "\n")
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(160, 50)) as pilot:
        await wait_until(pilot, app.screen_drawn.is_set, what="the full screen")
        assert app.session.glance is None and app.session.forecast is None
        box = app.overview.forecast_panel.summary_box
        shown = "\n".join(box.render_line(y).text for y in range(box.size.height))
        assert "route length" in shown and "epochs" not in shown
        assert "forecast" not in dict(app.session.summary_rows())


def test_arrays_that_no_longer_fit_the_glance_drop_the_forecast():
    from geoloc_studio.app.changes import Change
    from geoloc_studio.app.loader import StudioData
    from geoloc_studio.app.session import Session
    from geoloc_studio.forecast.glance import ForecastGlance

    session = Session()
    session.data = StudioData(None, None, None, [], ForecastGlance("key", 3, 4, 5, 50.0, 0, 0.0, {}))
    # The inputs changed between the start's glance and the arrays' read: the cache no longer fits.
    changes = session.take_arrays(StudioData(None, None, None, []))
    assert changes & Change.PROJECT and session.glance is None and session.summary_rows() is None
    assert "no longer fits the project" in session.data.errors[0]
