"""Inputs that would run for hours: each command estimates its time from the input sizes before
starting (work units x the per-unit cost measured in benchmarks/bench_budget.py) and refuses above
``--max-hours`` with the numbers and the way out, writing nothing."""

from __future__ import annotations

import pytest
from hostile_kit import GPS_TLE, X0, Y0, assert_refused, case, cases, needs_tle, run, with_toml

from geoloc_studio.budget import RAY_CELL, SKY_TEST, Work, require_time

pytestmark = needs_tle
WINDOW = ["--start", "2022-02-04T06:00:00Z", "--end", "2022-02-05T06:00:00Z"]


@case("time budgets")
def test_forecast_over_a_fine_step_is_refused_above_max_hours(capsys, tmp_path):
    from hostile_kit import make_world

    world = make_world(tmp_path, with_toml("step_s = 600", "step_s = 1",
                                           with_toml("end_utc = 2022-02-04T06:20:00Z", "end_utc = 2022-02-04T12:00:00Z")))
    text = assert_refused(run(capsys, "forecast", world.project, "--max-hours", "0.0001"), 1,
                          "project.toml", "21,601 epochs", "of work", "sample-epoch-satellites at the measured",
                          "more than --max-hours 0.0001", "forecast.step_s", "or pass --max-hours 1")
    assert "bench_budget.py" in text
    assert not (world.project / "cache" / "forecast.npz").exists()
    world.assert_untouched()


@case("time budgets")
def test_satellites_over_a_long_span_is_refused(capsys, world):
    out = world.base / "sats.csv"
    text = assert_refused(run(capsys, "satellites", GPS_TLE, "--lat", "51.5", "--lon", "-0.1", *WINDOW, "--step-s", "1",
                              "-o", out, "--max-hours", "0.001"), 1,
                          "86,401 epochs", "satellite-epochs at the measured", "more than --max-hours 0.001",
                          "use a larger --step-s")
    assert "--max-hours 1" in text
    assert not out.exists()
    world.assert_untouched()


@case("time budgets")
def test_horizon_with_a_tiny_azimuth_step_is_refused(capsys, world):
    points = world.base / "points.csv"
    points.write_text("id,x,y\n" + "".join(f"p{i},{X0 + i % 200},{Y0 + 200.5}\n" for i in range(200)))
    world.freeze()
    out = world.base / "h.csv"
    assert_refused(run(capsys, "horizon", world.project / "dsm.tif", points, "-o", out, "--azimuth-step-deg", "0.01",
                       "--max-distance-m", "5000", "--max-hours", "0.001"), 1,
                   "points.csv", "200 points x 36,000 azimuths", "566 cells of 1 m",
                   "ray-cell steps at the measured", "a larger --azimuth-step-deg")
    assert not out.exists()
    world.assert_untouched()


@case("time budgets")
def test_build_map_of_a_long_segment_is_refused_at_the_default_limit(capsys, tmp_path):
    from hostile_kit import make_world

    # a 10 km straight route and one segment over all of it: ~6,700 keyframes at 1.5 m
    world = make_world(tmp_path)
    (world.project / "route.csv").write_text(f"x,y\n{X0},{Y0 + 200.5}\n{X0 + 10000},{Y0 + 200.5}\n")
    toml = (world.project / "project.toml").read_text()
    (world.project / "project.toml").write_text(toml + '\n[[segments]]\nid = "seg-001"\nstart_m = 0.0\nend_m = 10000.0\n'
                                                'mode = "visual"\nsource = "manual"\n')
    world.freeze()
    # the mapping's keyframe^2 term is ~92 % of it (session 4's mapper, the default since session 8):
    # the per-keyframe part falls under the tenth that the message names
    text = assert_refused(run(capsys, "build-map", world.project, "--segment", "seg-001", "--drive", "d"), 1,
                          "project.toml", "seg-001", "10,020 m with margins", "6,680 keyframes",
                          "about 20.5 h", "keyframe^2s at the measured", "more than --max-hours 8",
                          "a larger --spacing-m")
    assert "docs/mapping.md" in text
    assert not (world.project / "maps").exists()
    world.assert_untouched()


@case("time budgets")
def test_availability_map_of_a_big_box_is_refused_before_any_tile(capsys, world):
    out = world.base / "big.tif"
    tle = world.project / "tle" / "gps.txt"
    assert_refused(run(capsys, "availability-map", "--dsm", world.project / "dsm.tif", "--tle", tle,
                       "--bbox", f"{X0 - 100},{Y0 - 5000},{X0 + 5000},{Y0 + 400}", "--spacing-m", "1",
                       "--start", "2022-02-04T06:00:00Z", "--end", "2022-02-04T07:00:00Z", "--workers", "1",
                       "-o", out, "--max-hours", "1"), 1,
                   "big.tif", "cells of 1 m", "ray-cell steps at the measured", "bench_budget.py",
                   "more than --max-hours 1", "a larger --spacing-m")
    assert not out.exists()
    world.assert_untouched()


@pytest.mark.parametrize(("argv", "option"), cases("time budgets", [
    (["forecast", "{project}", "--max-hours", "0"], "--max-hours"),
    (["forecast", "{project}", "--max-hours", "nan"], "--max-hours"),
    (["build-map", "{project}", "--segment", "seg-001", "--drive", "d", "--max-hours", "-1"], "--max-hours"),
    (["horizon", "a.tif", "p.csv", "-o", "out.csv", "--max-hours", "inf"], "--max-hours"),
]))
def test_bad_max_hours_is_a_usage_error(capsys, world, argv, option):
    argv = [a.replace("{project}", str(world.project)) for a in argv]
    assert_refused(run(capsys, *argv), 2, option)
    world.assert_untouched()


@case("time budgets")
def test_a_long_estimate_is_announced_and_a_short_one_is_not():
    notes: list[str] = []
    long = Work([(1e9, SKY_TEST)])  # 230 s
    assert require_time(long, "x.toml: the forecast", "use a larger step_s", 1.0, note=notes.append) == pytest.approx(230)
    assert notes == ["x.toml: the forecast: about 4 min of work estimated (1e9 sample-epoch-satellites at the measured "
                     "230 ns each: benchmarks/bench_budget.py, visibility of the sample route)"]
    require_time(Work([(1e6, RAY_CELL)]), "short", "", 1.0, note=notes.append)
    assert len(notes) == 1
