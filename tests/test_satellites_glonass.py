"""GLONASS slots from the real element sets of three dates, checked against published slot tables."""

from __future__ import annotations

from dataclasses import replace
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from sgp4.api import Satrec

from geoloc_studio.satellites import (
    glonass_slots,
    load_elements,
    nominal_slots_deg,
    satellite_ecef_m,
    slot_label,
    slots_from_positions,
    tle_checksum,
    vehicle_number,
)
from geoloc_studio.satellites.glonass import SLOT1_LATITUDE_DEG, SLOT_TOLERANCE_DEG

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_projects" / "urban_canyon" / "tle" / "glo-ops_2022-02-04.txt"
OTHER = ROOT / "tests" / "data" / "glonass"  # see SOURCES.md there

# GLONASS IAC constellation status of 24 October 2021 (tests/data/glonass/SOURCES.md): the vehicle
# in each slot; 753 is listed in 2/11 "unusable since 19.11.2020" next to 705K, the slot's holder.
IAC_2021_10_24 = {
    "730": 1, "747": 2, "744": 3, "759": 4, "756": 5, "733": 6, "745": 7, "743": 8,
    "702K": 9, "723": 10, "705K": 11, "758": 12, "721": 13, "752": 14, "757": 15, "736": 16,
    "751": 17, "754": 18, "720": 19, "719": 20, "755": 21, "735": 22, "732": 23, "760": 24,
}
# Bern SATELLIT_I20.SAT (SOURCES.md) on the two dates: slots 1-24; 26 and 27 are its numbers for
# test satellites outside the nominal slots. On 2015-12-27 a new 737 arc starts in R12.
BERN = {
    "glo-ops_2014-09-17.txt": {
        "730": 1, "747": 2, "744": 3, "742": 4, "734": 5, "733": 6, "745": 7, "743": 8, "736": 9, "717": 10,
        "723": 11, "737": 12, "721": 13, "715": 14, "716": 15, "738": 16, "746": 17, "754": 18, "720": 19,
        "719": 20, "755": 21, "731": 22, "732": 23, "735": 24, "701K": 26,
    },
    "glo-ops_2015-12-27.txt": {
        "730": 1, "747": 2, "744": 3, "742": 4, "734": 5, "733": 6, "745": 7, "743": 8, "736": 9, "717": 10,
        "723": 11, "737": 12, "721": 13, "715": 14, "716": 15, "738": 16, "714": 17, "754": 18, "720": 19,
        "719": 20, "755": 21, "731": 22, "732": 23, "735": 24, "701K": 26, "702K": 27,
    },
}


def _slots(path):
    sats, _ = load_elements(path)
    fit = glonass_slots(sats)
    return sats, fit, {vehicle_number(s.name): int(fit.slot[k]) for k, s in enumerate(sats)}


def test_vehicle_numbers_and_labels():
    assert vehicle_number("COSMOS 2433 (720)       ") == "720"
    assert vehicle_number("COSMOS 2501 (702K)") == "702K"
    assert vehicle_number("GPS BIIR-2  (PRN 13)") is None
    assert slot_label(7) == "R07" and slot_label(24) == "R24"


def test_nominal_slots_are_the_icd_constellation():
    node, lat = nominal_slots_deg(datetime(1982, 12, 31, 21, 0, tzinfo=UTC))  # 00:00 MSK, 1 January 1983
    assert node[0] == pytest.approx(251.25) and lat[0] == pytest.approx(SLOT1_LATITUDE_DEG)
    assert np.allclose(np.diff(lat[:8]) % 360, 315.0)  # slot j + 1 is 45 deg behind slot j
    assert np.allclose(node[[8, 16]], [(251.25 + 120) % 360, (251.25 + 240) % 360])
    assert np.allclose((lat[[8, 16]] - lat[0]) % 360, [15.0, 30.0])  # the planes' phase offset
    # One nominal draconic period later every slot is back where it was; the planes have regressed.
    node2, lat2 = nominal_slots_deg(datetime(1982, 12, 31, 21, 0, tzinfo=UTC) + timedelta(seconds=40544))
    assert np.allclose(lat2, lat) and -0.02 < (node2[0] - node[0]) < -0.01


def test_sample_2022_slots_match_the_iac_status_table():
    sats, fit, got = _slots(SAMPLE)
    assert len(sats) == 25
    assert {v: s for v, s in got.items() if s} == IAC_2021_10_24  # all 24 slots, none wrong
    k = next(i for i, s in enumerate(sats) if vehicle_number(s.name) == "753")
    assert fit.slot[k] == 0 and "shares R11 with 705K" in fit.reasons[k] and "705K is clearly nearer" in fit.reasons[k]
    assert np.nanmax(np.abs(fit.along_track_deg[fit.slot > 0])) < 8.0  # 39 years after the ICD's epoch


@pytest.mark.parametrize("name", sorted(BERN))
def test_other_dates_no_wrong_slot_and_spares_keep_their_number(name):
    sats, fit, got = _slots(OTHER / name)
    truth = BERN[name]
    labelled = {v: s for v, s in got.items() if s}
    assert len(labelled) >= 22
    assert all(truth.get(v) == s for v, s in labelled.items()), {v: (s, truth.get(v)) for v, s in labelled.items()}
    reason = {vehicle_number(s.name): fit.reasons[k] for k, s in enumerate(sats)}
    # Spares and test satellites sit in or near occupied slots: none of them gets one.
    for spare in ("712", "725", "701K"):
        assert got[spare] == 0 and reason[spare]
    assert reason["712"].startswith("off its plane")  # an old spare of another inclination
    assert "shares R21 with 755" in reason["725"]
    assert got["755"] == 21
    if name == "glo-ops_2015-12-27.txt":
        assert reason["746"].startswith("between slots") and reason["714"].startswith("between slots")


def test_planes_are_clustered_120_deg_apart():
    sats, fit, _ = _slots(SAMPLE)
    nodes = np.array([np.degrees(s.satrec.nodeo) for s in sats])
    for p in (1, 2, 3):
        members = fit.plane == p
        assert members.sum() >= 8
        assert set(fit.slot[members & (fit.slot > 0)]) == set(range(8 * p - 7, 8 * p + 1))
        spread = (nodes[members] - nodes[members][0] + 180) % 360 - 180
        assert np.ptp(spread) < 3.0  # one plane: the nodes agree (element-set epochs differ by days)
    medians = [np.median(nodes[fit.plane == p]) for p in (1, 2, 3)]
    assert (medians[1] - medians[0]) % 360 == pytest.approx(120, abs=3)
    assert (medians[2] - medians[1]) % 360 == pytest.approx(120, abs=3)


def _moved(sat, field_cols: tuple[int, int], delta: float):
    """``sat`` with the line-2 field in columns ``field_cols`` moved by ``delta`` (a real TLE again)."""
    lines = Path(sat.source.rsplit(":", 1)[0]).read_text().splitlines()
    row = int(sat.source.rsplit(":", 1)[1])
    l1, l2 = lines[row - 1].rstrip(), lines[row].rstrip()
    a, b = field_cols
    l2 = l2[:a] + f"{(float(l2[a:b]) + delta) % 360:8.4f}" + l2[b:]
    l2 = l2[:68] + str(tle_checksum(l2))
    return replace(sat, satrec=Satrec.twoline2rv(l1, l2))


@pytest.mark.parametrize(("cols", "delta", "why"), [
    ((43, 51), 22.5, "between slots"),  # mean anomaly: half-way to the next slot
    ((43, 51), SLOT_TOLERANCE_DEG + 6, "between slots"),  # 745 sits 3.6 deg behind R07: now 12.4 ahead
    ((17, 25), 8.0, "off its plane"),  # node: out of its plane, still near a GLONASS one
    ((17, 25), 60.0, "not in a GLONASS plane"),
])
def test_a_perturbed_orbit_gets_no_slot(cols, delta, why):
    sats, fit, _ = _slots(SAMPLE)
    k = next(i for i, s in enumerate(sats) if vehicle_number(s.name) == "745")
    assert fit.slot[k] == 7
    moved = list(sats)
    moved[k] = _moved(sats[k], cols, delta)
    again = glonass_slots(moved, fit.epoch_utc)
    assert again.slot[k] == 0 and again.reasons[k].startswith(why)
    others = np.arange(len(sats)) != k
    assert np.array_equal(again.slot[others], fit.slot[others])  # the rest keep their slots


def test_forecast_positions_give_the_same_slots_as_the_elements():
    sats, _ = load_elements(sorted(SAMPLE.parent.glob("*.txt")))
    fit = glonass_slots(sats)
    start = np.datetime64("2022-02-04T12:00:00")
    times = start + np.arange(0, 4 * 3600, 300).astype("timedelta64[s]")
    itrs = satellite_ecef_m(sats, times)
    from_positions = slots_from_positions(itrs, times, [s.name for s in sats], [s.constellation for s in sats])
    assert np.array_equal(from_positions.slot, fit.slot)
    assert (fit.slot > 0).sum() == 24 and all(fit.slot[k] == 0 for k, s in enumerate(sats) if s.constellation != "glonass")
    assert from_positions.reasons[0] == "not GLONASS" or sats[0].constellation == "glonass"


def test_the_glonass_slots_command(capsys):
    from geoloc_studio.cli.main import main

    assert main(["glonass-slots", str(OTHER / "glo-ops_2015-12-27.txt")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("29 GLONASS satellites at 2015-12-27 ") and "; 22 in a slot" in out
    rows = {line.split()[1]: line for line in out.splitlines()[2:]}
    assert rows["743"].startswith("R08 ") and rows["712"].startswith("R712 ")
    assert "off its plane" in rows["712"] and "between slots" in rows["746"]
    gps = SAMPLE.parent / "gps-ops_2022-02-04.txt"
    assert main(["glonass-slots", str(gps)]) == 1
    assert "no GLONASS element sets in" in capsys.readouterr().err


def test_no_position_and_no_glonass_are_said():
    from geoloc_studio.satellites import fit_slots

    epoch = datetime(2022, 2, 4, 12, tzinfo=UTC)
    node, lat = nominal_slots_deg(epoch)
    fit = fit_slots(np.r_[node[:2], np.nan], np.r_[lat[:2], 10.0], epoch, ["a", "b", "c"])
    assert list(fit.slot) == [1, 2, 0] and fit.reasons == ["", "", "no position at the slot epoch"]
    gps, _ = load_elements(SAMPLE.parent / "gps-ops_2022-02-04.txt")
    none = glonass_slots(gps)
    assert not none.slot.any() and set(none.reasons) == {"not GLONASS"}
