import json
from datetime import UTC, datetime
from pathlib import Path

import pytest
from sgp4 import exporter

from geoloc_studio.errors import InputError
from geoloc_studio.satellites import constellation_of, load_elements, stale_warnings, tle_checksum

TLE_DIR = Path(__file__).resolve().parents[1] / "sample_projects" / "urban_canyon" / "tle"
SETS = sorted(TLE_DIR.glob("*.txt"))
pytestmark = pytest.mark.skipif(not SETS, reason="shared element sets not present")


def test_real_sets_load_and_tag_constellations():
    sats, problems = load_elements(SETS)
    assert problems == []
    counts = {c: sum(s.constellation == c for s in sats) for c in ("gps", "galileo", "glonass", "beidou")}
    assert counts == {"gps": 31, "galileo": 28, "glonass": 25, "beidou": 50}
    gps = next(s for s in sats if s.norad_id == 24876)
    assert gps.name == "GPS BIIR-2  (PRN 13)"
    assert gps.source.endswith("gps-ops_2022-02-04.txt:2")
    assert gps.epoch_utc.strftime("%Y-%m-%d %H:%M") == "2022-02-03 17:49"


def test_constellation_from_name_then_file():
    assert constellation_of("GSAT0101 (PRN E11)") == "galileo"
    assert constellation_of("COSMOS 2433 (720)") == "glonass"
    assert constellation_of("COSMOS 2251") == "other"
    assert constellation_of("COSMOS 2251", "glo-ops.txt") == "glonass"
    assert constellation_of("BEIDOU-3 G2") == "beidou"
    assert constellation_of("QZS-2 (QZSS/PRN 184)") == "qzss"
    assert constellation_of("NORAD 12345", "gps-ops.txt") == "gps"


def test_checksum_and_malformed_lines_are_reported_with_file_and_line(tmp_path):
    lines = (TLE_DIR / "gps-ops_2022-02-04.txt").read_text().splitlines()[:9]
    good_l1 = lines[1]
    assert tle_checksum(good_l1) == int(good_l1[68])
    bad = list(lines)
    bad[1] = good_l1[:68] + str((int(good_l1[68]) + 1) % 10)  # wrong checksum, line 2
    bad[5] = bad[5][:40]  # truncated line 2 of the second satellite, line 6
    bad.insert(7, "JUNK NAME")  # the third name line is now followed by another name line
    path = tmp_path / "bad.txt"
    path.write_text("\n".join(bad) + "\n")
    with pytest.raises(InputError) as err:
        load_elements(path)
    msg = str(err.value)
    assert f"{path}:2: bad TLE checksum" in msg
    assert f"{path}:6: TLE line 2 has 40 columns, expected 69" in msg
    assert f"{path}:7: name line {lines[6].strip()!r} is not followed by TLE line 1" in msg
    sats, problems = load_elements(path, strict=False)
    assert [(s.norad_id, s.name) for s in sats] == [(int(lines[7][2:7]), "JUNK NAME")]
    assert len(problems) == 3


def _omm_records():
    sats, _ = load_elements(TLE_DIR / "gps-ops_2022-02-04.txt")
    return sats[:3], [exporter.export_omm(s.satrec, s.name) for s in sats[:3]]


def test_omm_json_csv_xml_give_the_same_satellites(tmp_path):
    sats, records = _omm_records()
    (tmp_path / "gps.json").write_text(json.dumps(records))
    keys = list(records[0])
    csv = ",".join(keys) + "\n" + "\n".join(",".join(str(r[k]) for k in keys) for r in records) + "\n"
    (tmp_path / "gps.csv").write_text(csv)
    body = "".join(
        "<omm><body><segment><metadata>"
        + "".join(f"<{k}>{r[k]}</{k}>" for k in ("OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME", "TIME_SYSTEM",
                                                 "MEAN_ELEMENT_THEORY"))
        + "</metadata><data><meanElements>"
        + "".join(f"<{k}>{r[k]}</{k}>" for k in ("EPOCH", "MEAN_MOTION", "ECCENTRICITY", "INCLINATION", "RA_OF_ASC_NODE",
                                                 "ARG_OF_PERICENTER", "MEAN_ANOMALY"))
        + "</meanElements><tleParameters>"
        + "".join(f"<{k}>{r[k]}</{k}>" for k in ("EPHEMERIS_TYPE", "CLASSIFICATION_TYPE", "NORAD_CAT_ID", "ELEMENT_SET_NO",
                                                 "REV_AT_EPOCH", "BSTAR", "MEAN_MOTION_DOT", "MEAN_MOTION_DDOT"))
        + "</tleParameters></data></segment></body></omm>"
        for r in records)
    (tmp_path / "gps.xml").write_text(f'<?xml version="1.0"?><ndm>{body}</ndm>')
    for name in ("gps.json", "gps.csv", "gps.xml"):
        got, problems = load_elements(tmp_path / name)
        assert problems == []
        assert [s.norad_id for s in got] == [s.norad_id for s in sats]
        assert [s.constellation for s in got] == ["gps"] * 3
        for a, b in zip(got, sats):
            assert abs((a.epoch_utc - b.epoch_utc).total_seconds()) < 1e-3
            assert a.satrec.inclo == pytest.approx(b.satrec.inclo)


def test_bad_omm_names_the_file(tmp_path):
    (tmp_path / "x.json").write_text('[{"OBJECT_NAME": "GPS X"}]')
    with pytest.raises(InputError, match=r"x.json:record 1: bad OMM record"):
        load_elements(tmp_path / "x.json")
    (tmp_path / "y.json").write_text('[{"OBJECT_NAME": ')
    with pytest.raises(InputError, match=r"y.json:1: invalid OMM JSON"):
        load_elements(tmp_path / "y.json")
    with pytest.raises(InputError, match="element set file not found"):
        load_elements(tmp_path / "none.txt")


def test_stale_element_sets_warn_per_file():
    sats, _ = load_elements(SETS)
    start = datetime(2022, 2, 20, tzinfo=UTC)
    warnings = stale_warnings(sats, start, datetime(2022, 2, 21, tzinfo=UTC))
    assert len(warnings) == 4 and all("days from the time window" in w for w in warnings)
    near = stale_warnings(sats, datetime(2022, 2, 4, tzinfo=UTC), datetime(2022, 2, 5, tzinfo=UTC))
    assert len(near) < 4
