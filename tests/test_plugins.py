"""The NMEA route-importer plugin, installed on its own, is found through its entry point."""

from __future__ import annotations

from functools import reduce

import numpy as np
import pytest

from geoloc_studio.errors import InputError
from geoloc_studio.plugins import installed, route_importer_for
from geoloc_studio.route import read_route


def nmea(body: str) -> str:
    return f"${body}*{reduce(lambda a, c: a ^ ord(c), body, 0):02X}"


def test_nmea_plugin_is_registered():
    assert "nmea" in [p.name for p in installed()["geoloc_studio.route_importers"]]
    assert route_importer_for(".NMEA") is not None


def test_route_from_nmea_log(tmp_path):
    path = tmp_path / "drive.nmea"
    path.write_text("\n".join([
        nmea("GPGGA,120000.00,5130.0000,N,00007.2000,W,4,12,0.8,20.0,M,45.0,M,,"),
        nmea("GPGGA,120001.00,5130.0000,N,00007.2000,W,0,00,,,M,,M,,"),  # no fix: skipped
        nmea("GNRMC,120002.00,A,5130.0540,N,00007.2000,W,10.0,0.0,040222,,,A"),
    ]))
    line = read_route(path, crs="EPSG:27700")
    assert len(line.xy_m) == 2
    # 0.054 arc-minutes of latitude = 100.1 m on the ground; BNG scale here is ~0.9996.
    assert line.length_m == pytest.approx(100.1, abs=0.3)
    # Due true north; grid north is ~1.47 deg east of it here, so the grid x falls by 100 tan(1.47).
    assert np.diff(line.xy_m[:, 0])[0] == pytest.approx(-2.57, abs=0.05)


def test_nmea_bad_checksum_names_the_line(tmp_path):
    path = tmp_path / "bad.nmea"
    good = nmea("GPGGA,120000.00,5130.0000,N,00007.2000,W,4,12,0.8,20.0,M,45.0,M,,")
    path.write_text(good + "\n" + good[:-2] + "00\n")
    with pytest.raises(InputError, match=r"bad.nmea:2: NMEA checksum mismatch"):
        read_route(path, crs="EPSG:27700")
