"""Numbers on the command line: zero, negative, NaN, infinite, absurd; each a usage error naming the option."""

from __future__ import annotations

import pytest
from hostile_kit import GPS_TLE, assert_refused, cases, needs_tle, run

pytestmark = needs_tle
P = "{project}"
SAT = ["satellites", str(GPS_TLE), "--lat", "51.5", "--lon", "-0.1", "--start", "2022-02-04T06:00:00Z",
       "--end", "2022-02-04T07:00:00Z", "-o", "{out}"]

BAD = [
    (["build-map", P, "--segment", "seg-001", "--drive", "d", "--spacing-m", "0"], "--spacing-m"),
    (["build-map", P, "--segment", "seg-001", "--drive", "d", "--spacing-m", "nan"], "--spacing-m"),
    (["build-map", P, "--segment", "seg-001", "--drive", "d", "--max-points-per-100m", "0"], "--max-points-per-100m"),
    (["build-map", P, "--segment", "seg-001", "--drive", "d", "--descriptor-dims", "0"], "--descriptor-dims"),
    (["build-map", P, "--segment", "seg-001", "--drive", "d", "--descriptor-dims", "4096"], "--descriptor-dims"),
    (["build-map", P, "--segment", "seg-001", "--drive", "d", "--geoid-height-m", "1e6"], "--geoid-height-m"),
    (["build-map", P, "--segment", "seg-001", "--drive", "d", "--antenna-above-camera-m", "inf"],
     "--antenna-above-camera-m"),
    (["relocalise", P, "--segment", "seg-001", "--drive", "d", "--every", "0"], "--every"),
    (["relocalise", P, "--segment", "seg-001", "--drive", "d", "--every", "-3"], "--every"),
    (["horizon", "a.tif", "p.csv", "-o", "{out}", "--azimuth-step-deg", "7"], "--azimuth-step-deg"),
    (["horizon", "a.tif", "p.csv", "-o", "{out}", "--azimuth-step-deg", "0.0000001"], "--azimuth-step-deg"),
    (["horizon", "a.tif", "p.csv", "-o", "{out}", "--max-distance-m", "-1"], "--max-distance-m"),
    (["horizon", "a.tif", "p.csv", "-o", "{out}", "--max-distance-m", "1e12"], "--max-distance-m"),
    (["horizon", "a.tif", "p.csv", "-o", "{out}", "--antenna-height-m", "nan"], "--antenna-height-m"),
    (["drive", "coverage", P, "--margin-m", "nan"], "--margin-m"),
    (["drive", "coverage", P, "--margin-m", "-5"], "--margin-m"),
    (["drive", "generate-sample", P, "--workers", "0"], "--workers"),
    ([*SAT[:-2], "--step-s", "0", "-o", "{out}"], "--step-s"),
    ([*SAT[:-2], "--step-s", "9223372036854775807", "-o", "{out}"], "--step-s"),
    ([*SAT[:-2], "--step-s", "1.5", "-o", "{out}"], "--step-s"),
    ([*SAT[:2], "--lat", "95", *SAT[4:]], "--lat"),
    ([*SAT[:2], "--lat", "nan", *SAT[4:]], "--lat"),
    ([*SAT[:4], "--lon", "inf", *SAT[6:]], "--lon"),
    ([*SAT, "--height-m", "1e9"], "--height-m"),
    ([*SAT[:6], "--start", "yesterday", *SAT[8:]], "--start"),
]


@pytest.mark.parametrize(("argv", "option"), cases("CLI numbers", BAD))
def test_bad_number_is_a_usage_error(capsys, world, argv, option):
    out = world.base / "out.csv"
    argv = [a.replace("{project}", str(world.project)).replace("{out}", str(out)) for a in argv]
    assert_refused(run(capsys, *argv), 2, option)
    assert not out.exists()
    world.assert_untouched()
