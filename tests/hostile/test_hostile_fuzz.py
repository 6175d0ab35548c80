"""Fuzzing the parsers with hypothesis: whatever the bytes, only the tool's own errors come out."""

from __future__ import annotations

import contextlib
import json
import tempfile
from pathlib import Path

from hostile_kit import GPS_TLE, PINHOLE_K, PROJECT_TOML, case, needs_tle
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geoloc_studio.errors import GeolocError

FUZZ = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                        HealthCheck.function_scoped_fixture])
TMP = Path(tempfile.mkdtemp(prefix="geoloc-fuzz-"))


def _file(name: str, data: bytes | str) -> Path:
    path = TMP / name
    path.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8", "surrogatepass"))
    return path


def _mutations(seed: bytes):
    """The seed with bytes flipped, cut, duplicated or inserted: near-valid inputs reach deep code."""
    return st.one_of(
        st.binary(max_size=400),
        st.tuples(st.integers(0, len(seed)), st.integers(0, len(seed))).map(lambda ab: seed[:min(ab)] + seed[max(ab):]),
        st.lists(st.tuples(st.integers(0, max(0, len(seed) - 1)), st.integers(0, 255)), min_size=1, max_size=20).map(
            lambda edits: _apply(seed, edits)),
        st.tuples(st.integers(0, len(seed)), st.binary(min_size=1, max_size=40)).map(
            lambda ib: seed[:ib[0]] + ib[1] + seed[ib[0]:]),
    )


def _apply(seed: bytes, edits) -> bytes:
    b = bytearray(seed)
    for i, v in edits:
        if b:
            b[i % len(b)] = v
    return bytes(b)


@case("fuzzing")
@FUZZ
@given(_mutations(PROJECT_TOML.encode()))
def test_project_file(data):
    from geoloc_studio.project import Project

    (TMP / "proj").mkdir(exist_ok=True)
    _file("proj/project.toml", data)
    with contextlib.suppress(GeolocError):
        Project.load(TMP / "proj")


@needs_tle
@case("fuzzing")
@FUZZ
@given(_mutations("\n".join(GPS_TLE.read_text().splitlines()[:9]).encode() if GPS_TLE.exists() else b""))
def test_tle_text(data):
    from geoloc_studio.satellites import load_elements

    with contextlib.suppress(GeolocError):
        load_elements(_file("sets.txt", data), strict=False)


JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
                    lambda c: st.lists(c, max_size=5) | st.dictionaries(st.text(max_size=12), c, max_size=6),
                    max_leaves=30)
OMM_KEYS = ["OBJECT_NAME", "OBJECT_ID", "EPOCH", "MEAN_MOTION", "ECCENTRICITY", "INCLINATION", "RA_OF_ASC_NODE",
            "ARG_OF_PERICENTER", "MEAN_ANOMALY", "NORAD_CAT_ID", "BSTAR", "MEAN_MOTION_DOT", "MEAN_MOTION_DDOT",
            "EPHEMERIS_TYPE", "CLASSIFICATION_TYPE", "ELEMENT_SET_NO", "REV_AT_EPOCH"]


@case("fuzzing")
@FUZZ
@given(st.lists(st.dictionaries(st.sampled_from(OMM_KEYS), JSON | st.text(max_size=30), max_size=17), max_size=3))
def test_omm_json(records):
    from geoloc_studio.satellites import load_elements

    with contextlib.suppress(GeolocError):
        load_elements(_file("omm.json", json.dumps(records)), strict=False)


@case("fuzzing")
@FUZZ
@given(st.text(alphabet=st.sampled_from("0123456789.,-+eEnaifxy\n\r\"lonat "), max_size=200))
def test_route_csv(text):
    from geoloc_studio.route import read_route

    with contextlib.suppress(GeolocError):
        read_route(_file("route.csv", "x,y\n" + text), crs="EPSG:27700")


@case("fuzzing")
@FUZZ
@given(st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**12, 10**12),
                         min_size=0, max_size=4), max_size=6), st.booleans())
def test_route_geojson(coords, with_crs):
    from geoloc_studio.route import read_route

    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "LineString", "coordinates": coords}}]}
    if with_crs:
        doc["crs"] = {"type": "name", "properties": {"name": "EPSG:27700"}}
    with contextlib.suppress(GeolocError):
        read_route(_file("route.geojson", json.dumps(doc)))


def _small_mcap() -> bytes:
    import numpy as np

    from geoloc_studio.drives.write import DriveWriter

    path = TMP / "seed.mcap"
    with DriveWriter(path, "ros2", chunk_size=512) as w:
        for k in range(4):
            t = 1_643_965_200_000_000_000 + k * 100_000_000
            w.compressed_image(t, bytes(np.arange(64, dtype=np.uint8)))
            w.camera_info(t, PINHOLE_K, 640, 480)
            w.navsat_fix(t, 51.51, -0.13, 40.0, 2, [4e-4, 0, 0, 0, 4e-4, 0, 0, 0, 1e-3])
    return path.read_bytes()


@case("fuzzing")
@FUZZ
@given(_mutations(_small_mcap()))
def test_mcap(data):
    from geoloc_studio.drives.info import drive_info

    with contextlib.suppress(GeolocError):
        drive_info(_file("drive.mcap", data))


@case("fuzzing")
@FUZZ
@given(st.dictionaries(st.sampled_from(["format", "schema_version", "files", "tiles", "origin_m", "crs", "descriptor",
                                        "camera", "segment"]), JSON, max_size=9), st.booleans())
def test_map_pack_manifest(doc, our_format):
    from geoloc_studio.mapping.mappack import MapPack

    pack = TMP / "pack"
    pack.mkdir(exist_ok=True)
    if our_format:
        doc = {**doc, "format": "geoloc-studio-map-pack", "schema_version": 1}
    _file("pack/manifest.json", json.dumps(doc))
    with contextlib.suppress(GeolocError):
        MapPack.open(pack)
