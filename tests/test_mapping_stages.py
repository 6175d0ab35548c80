"""Stage keys and markers: what invalidates a finished stage, and what does not."""

from __future__ import annotations

import numpy as np

from geoloc_studio.mapping import build
from geoloc_studio.mapping.build import BuildConfig, BuildInputs, stage_keys
from geoloc_studio.mapping.stages import is_done, mark_done, note_elapsed, read_marker


def _inputs(geoid_m: float) -> BuildInputs:
    route = np.array([[0.0, 0.0], [0.0, 100.0]])
    return BuildInputs("s", 20.0, 80.0, 10.0, "EPSG:27700", route, np.array([0.0, 100.0]),
                       {"name": "d", "path": "d.mcap", "sha256": "ab" * 32, "geoid_height_m": geoid_m},
                       lambda: ([], [], None))


def test_geoid_height_and_stage_version_are_part_of_the_keys(monkeypatch):
    a = stage_keys(_inputs(45.9), BuildConfig())
    assert a == stage_keys(_inputs(45.9), BuildConfig())
    b = stage_keys(_inputs(0.0), BuildConfig())
    assert all(a[s] != b[s] for s in build.STAGES)  # every fix height changed: everything downstream too
    monkeypatch.setitem(build.STAGE_VERSIONS, "georef", build.STAGE_VERSIONS["georef"] + 1)
    c = stage_keys(_inputs(45.9), BuildConfig())
    assert [s for s in build.STAGES if c[s] != a[s]] == ["georef", "cleanup", "mappack"]


def test_elapsed_time_note_keeps_the_stage_done(tmp_path):
    out = tmp_path / "x.bin"
    out.write_bytes(b"data")
    mark_done(tmp_path, "sfm", "k1", [out], {"registered": 3})
    note_elapsed(tmp_path, "sfm", 12.3456)
    assert is_done(tmp_path, "sfm", "k1")
    m = read_marker(tmp_path, "sfm")
    assert m["elapsed_s"] == 12.346 and m["info"] == {"registered": 3}
    out.write_bytes(b"changed")
    assert not is_done(tmp_path, "sfm", "k1")
