import csv
from pathlib import Path

import numpy as np
import pytest
from skyfield.api import EarthSatellite, wgs84

from geoloc_studio.cli.main import main
from geoloc_studio.satellites import azel_deg, load_elements, satellite_ecef_m, skyfield_times
from geoloc_studio.satellites.azel import timescale

SETS = sorted((Path(__file__).resolve().parents[1] / "sample_projects" / "urban_canyon" / "tle").glob("*.txt"))
pytestmark = pytest.mark.skipif(not SETS, reason="shared element sets not present")
TIMES = np.arange(np.datetime64("2022-02-04T06:00:00"), np.datetime64("2022-02-04T18:00:01"), np.timedelta64(1800, "s"))


def test_vectorised_azel_matches_skyfield_for_several_observers():
    sats, _ = load_elements(SETS)
    lon = np.array([-0.1003, -2.9350, 11.9700])
    lat = np.array([51.5145, 43.2630, 57.7000])
    h = np.array([60.0, 30.0, 5.0])
    az, el = azel_deg(lon, lat, h, satellite_ecef_m(sats, TIMES))
    t = skyfield_times(TIMES)
    ts = timescale()
    worst_el = worst_az = 0.0
    for k in range(3):
        obs = wgs84.latlon(lat[k], lon[k], elevation_m=h[k])
        for i, s in enumerate(sats):
            alt, azi, _ = (EarthSatellite.from_satrec(s.satrec, ts) - obs).at(t).altaz()
            worst_el = max(worst_el, np.abs(alt.degrees - el[k, i]).max())
            up = alt.degrees > 0
            if up.any():
                worst_az = max(worst_az, np.abs((azi.degrees[up] - az[k, i, up] + 180) % 360 - 180).max())
    assert worst_el < 1e-6 and worst_az < 1e-6


def test_cli_rows_agree_with_skyfield(tmp_path):
    out = tmp_path / "sats.csv"
    rc = main(["satellites", *map(str, SETS), "--lat", "51.5145", "--lon", "-0.1003", "--height-m", "60",
               "--start", "2022-02-04T06:00:00Z", "--end", "2022-02-04T08:00:00Z", "--step-s", "900", "-o", str(out)])
    assert rc == 0
    rows = list(csv.DictReader(out.open()))
    assert list(rows[0]) == ["time_utc", "norad_id", "name", "constellation", "azimuth_deg", "elevation_deg"]
    sats = {s.norad_id: s for s in load_elements(SETS)[0]}
    ts = timescale()
    obs = wgs84.latlon(51.5145, -0.1003, elevation_m=60.0)
    epochs = {r["time_utc"] for r in rows}
    assert len(epochs) == 9
    for r in rows:
        t = ts.from_datetime(np.datetime64(r["time_utc"][:-1]).astype("datetime64[s]").item().replace(
            tzinfo=__import__("datetime").timezone.utc))
        alt, azi, _ = (EarthSatellite.from_satrec(sats[int(r["norad_id"])].satrec, ts) - obs).at(t).altaz()
        assert float(r["elevation_deg"]) > 0
        assert abs(float(r["elevation_deg"]) - alt.degrees) < 0.01
        assert abs((float(r["azimuth_deg"]) - azi.degrees + 180) % 360 - 180) < 0.01
    # every satellite above 0 deg is listed
    per_epoch = {}
    for r in rows:
        per_epoch.setdefault(r["time_utc"], 0)
        per_epoch[r["time_utc"]] += 1
    t0 = ts.utc(2022, 2, 4, 6)
    up = sum((EarthSatellite.from_satrec(s.satrec, ts) - obs).at(t0).altaz()[0].degrees > 0 for s in sats.values())
    assert per_epoch["2022-02-04T06:00:00Z"] == up


def test_cli_rejects_bad_usage(tmp_path, capsys):
    rc = main(["satellites", str(SETS[0]), "--lat", "95", "--lon", "0", "--start", "2022-02-04T06:00:00Z",
               "--end", "2022-02-04T07:00:00Z", "-o", str(tmp_path / "x.csv")])
    assert rc == 2
    assert "--lat" in capsys.readouterr().err
