import json
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest
from rasterio.transform import from_origin

from geoloc_studio.cli.main import main
from geoloc_studio.errors import CancelledError, InputError
from geoloc_studio.forecast import load_cached, run_forecast, sky_tracks
from geoloc_studio.project import Project, Segment
from terrain_fixtures import X0, Y0, write_tif

SETS = sorted((Path(__file__).resolve().parents[1] / "sample_projects" / "urban_canyon" / "tle").glob("*.txt"))
pytestmark = pytest.mark.skipif(not SETS, reason="shared element sets not present")

TOML = """schema_version = 1
name = "mini"
crs = "EPSG:27700"

[inputs]
dsm = ["dsm.tif"]
elements = [{elements}]

[inputs.route]
path = "route.geojson"

[forecast]
sample_spacing_m = 5.0
antenna_height_m = 1.5
azimuth_step_deg = 4.0
max_distance_m = 120.0
elevation_cutoff_deg = 10.0
start_utc = 2022-02-04T06:00:00Z
end_utc = 2022-02-04T12:00:00Z
step_s = 900
constellations = ["gps", "galileo", "glonass", "beidou"]
min_satellites = 4
max_pdop = 6.0
availability_threshold = 0.95
min_segment_length_m = 20.0
merge_gap_m = 30.0
margin_m = 10.0
"""


def make_project(root: Path, route_dx: float = 0.0, quay_and_bridge: bool = False) -> Project:
    """A 400 m east-west route; 250-350 m of it runs between 60 m walls 6 m either side.

    ``quay_and_bridge``: at 50-100 m a quay 3 m below the street starts 2 m south of the route,
    and at 150 m a footbridge 4 m wide crosses it 8 m up.
    """
    root.mkdir(parents=True, exist_ok=True)
    z = np.full((500, 800), 10.0, np.float32)  # covers the route buffered by more than max_distance_m
    # the route runs along y = Y0 + 250 (row 250); walls on rows 244 and below / 256 and above
    z[200:244, 250 + 150 : 350 + 150] = 70.0
    z[256:300, 250 + 150 : 350 + 150] = 70.0
    if quay_and_bridge:
        z[252:300, 50 + 150 : 100 + 150] = 7.0
        z[200:300, 148 + 150 : 152 + 150] = 18.0
    write_tif(root / "dsm.tif", z, from_origin(X0 - 150, Y0 + 500, 1, 1))
    (root / "tle").mkdir(exist_ok=True)
    for s in SETS:
        shutil.copy(s, root / "tle" / s.name)
    y = Y0 + 249.5
    route = {"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "EPSG:27700"}},
             "features": [{"type": "Feature", "properties": {},
                           "geometry": {"type": "LineString", "coordinates": [[X0 + route_dx, y], [X0 + 400 + route_dx, y]]}}]}
    (root / "route.geojson").write_text(json.dumps(route))
    elements = ", ".join(f'"tle/{s.name}"' for s in SETS)
    (root / "project.toml").write_text(TOML.format(elements=elements))
    return Project.load(root)


@pytest.fixture(scope="module")
def mini(tmp_path_factory):
    root = tmp_path_factory.mktemp("mini") / "proj"
    project = make_project(root)
    seen = []
    result = run_forecast(project, progress=lambda f, m: seen.append((f, m)), use_cache=False)
    return project, result, seen


def test_canyon_is_denied_and_open_street_is_not(mini):
    _project, r, seen = mini
    assert r.n_samples == 81 and r.n_epochs == 25 and r.route_length_m == pytest.approx(400.0)
    assert r.horizon_deg.shape == (81, 90) and r.usable.shape == (81, 25)
    assert len(r.segments) == 1
    seg = r.segments[0]
    assert seg.id == "seg-001" and seg.source == "auto"
    assert 230 <= seg.start_m <= 262 and 338 <= seg.end_m <= 370
    open_street = (r.chainage_m < 200) | (r.chainage_m > 400 - 10)
    assert (r.availability[open_street] == 1.0).all()
    mid = r.sample_at(300.0)
    # 60 m walls 6 m away: straight across the street the horizon is atan(58.5 / 6.5)
    north = np.flatnonzero(r.azimuths_deg == 0.0)[0]
    assert r.horizon_deg[mid, north] == pytest.approx(np.degrees(np.arctan(58.5 / 6.5)), abs=0.3)
    assert r.sky_view_factor[mid] < 0.3 < r.sky_view_factor[0]
    assert not r.unknown.any()
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0


def test_rays_leaving_the_dsm_flag_samples_unknown(tmp_path):
    project = make_project(tmp_path / "edge", route_dx=-90.0)  # the west end is 60 m from the DSM edge
    r = run_forecast(project, use_cache=False)
    assert r.unknown[r.chainage_m < 10].all() and not r.unknown[r.chainage_m > 100].any()
    assert (r.covered_m[0] < 120).any() and np.isfinite(r.horizon_deg[0]).all()


def test_antenna_stands_on_a_street_above_a_quay_but_not_on_a_bridge(tmp_path):
    # The ground's 10th percentile within 4 m finds the quay, 3 m under the street the route is on:
    # an antenna 1.5 m over the quay would be inside the street's own cells, its sky shut all round.
    project = make_project(tmp_path / "quay", quay_and_bridge=True)
    r = run_forecast(project, use_cache=False)
    street = (r.chainage_m >= 50) & (r.chainage_m <= 95)
    assert r.antenna_z_m[street] == pytest.approx(11.5) and (r.availability[street] == 1.0).all()
    assert r.antenna_z_m[r.sample_at(100.0)] > 10.0  # less of the quay in its disc: over the street anyway
    assert all(s.start_m > 150 for s in r.segments)  # the quay stretch is no denied segment
    lifted = next(w for w in r.warnings if "stand on a DSM cell" in w)
    assert lifted.startswith("10 of 81 samples (at 50-95 m)") and "up to 3.0 m above the ground found in the DSM" in lifted
    bridge = r.sample_at(150.0)
    assert r.antenna_z_m[bridge] == pytest.approx(11.5) and r.availability[bridge] == 0.0
    covered = next(w for w in r.warnings if "lie under a DSM surface" in w)
    assert covered.startswith("1 of 81 samples (at 150 m)")


def test_sky_tracks_agree_with_the_stored_counts(mini):
    project, r, _ = mini
    for i in (0, r.sample_at(300.0)):
        az, el, usable = sky_tracks(r, i)
        assert az.shape == el.shape == usable.shape == (r.sat_name.size, r.n_epochs)
        diff = np.abs(usable.sum(axis=0) - r.usable[i])
        assert diff.max() <= 1 and (diff > 0).mean() < 0.05  # float32 vs float64 at the mask edge only
    az2, _, _ = sky_tracks(load_cached(project), 0)  # the project's cached result
    np.testing.assert_allclose(az2, sky_tracks(r, 0)[0])


def test_cache_reloads_and_invalidates(mini, tmp_path):
    project, r, _ = mini
    cached = load_cached(project)
    assert cached is not None
    np.testing.assert_array_equal(cached.usable, r.usable)
    np.testing.assert_array_equal(cached.times_utc, r.times_utc)
    assert cached.segments == r.segments and cached.usable_by_constellation.keys() == r.usable_by_constellation.keys()
    copy = tmp_path / "copy"
    shutil.copytree(project.root, copy)
    p2 = Project.load(copy)
    assert load_cached(p2) is not None  # same inputs, same key
    p2.model.forecast.elevation_cutoff_deg = 15.0
    p2.save()
    assert load_cached(Project.load(copy)) is None
    p3 = Project.load(copy)
    p3.model.forecast.elevation_cutoff_deg = 10.0
    p3.save()
    assert load_cached(Project.load(copy)) is not None
    (copy / "tle" / SETS[0].name).write_text((copy / "tle" / SETS[0].name).read_text() + "\n")
    assert load_cached(Project.load(copy)) is None


def test_cli_forecast_updates_auto_segments_and_keeps_manual(mini, tmp_path, capsys):
    project, _, _ = mini
    copy = tmp_path / "cli"
    shutil.copytree(project.root, copy)
    p = Project.load(copy)
    p.model.segments = [Segment(id="seg-007", start_m=20, end_m=60, mode="visual", source="manual")]
    p.save()
    csv_path = tmp_path / "samples.csv"
    assert main(["forecast", str(copy), "--json", "--samples-csv", str(csv_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"route_length_m", "samples", "epochs", "denied_length_m", "segments"} <= set(out)
    assert [(s["id"], s["source"]) for s in out["segments"]] == [("seg-007", "manual"), ("seg-008", "auto")]
    assert set(out["segments"][1]) == {"id", "start_m", "end_m", "mode", "source", "availability", "min_usable",
                                       "unknown_samples", "unknown_length_m"}
    assert out["unknown_samples"] == 0 and out["unknown_length_m"] == 0
    assert out["disagreements"] and "seg-007" in out["disagreements"][0]
    saved = Project.load(copy).model.segments
    assert [(s.id, s.source) for s in saved] == [("seg-007", "manual"), ("seg-008", "auto")]
    lines = csv_path.read_text().splitlines()
    assert lines[0] == ("chainage_m,x,y,time_utc,usable,usable_gps,usable_galileo,usable_glonass,usable_beidou,"
                        "blocked,pdop,hdop,state")
    assert len(lines) == 1 + out["samples"] * out["epochs"]
    # a re-run keeps the ids
    assert main(["forecast", str(copy)]) == 0
    text = capsys.readouterr().out
    assert "seg-008" in text and "predicted map storage" in text
    assert [s.id for s in Project.load(copy).model.segments] == ["seg-007", "seg-008"]


def test_dsm_that_does_not_cover_the_route(tmp_path):
    project = make_project(tmp_path / "far", route_dx=5000.0)
    with pytest.raises(InputError, match="does not cover the route"):
        run_forecast(project, use_cache=False)


def test_cancel(tmp_path):
    project = make_project(tmp_path / "c")
    stop = threading.Event()
    stop.set()
    with pytest.raises(CancelledError):
        run_forecast(project, cancel=stop, use_cache=False)


def test_horizon_cli_says_where_the_antenna_stands(tmp_path, capsys):
    make_project(tmp_path / "quay", quay_and_bridge=True)
    points = tmp_path / "points.csv"
    points.write_text(f"id,x,y\nstreet,{X0 + 70.5},{Y0 + 249.5}\nbridge,{X0 + 150.5},{Y0 + 249.5}\n")
    out = tmp_path / "h.csv"
    assert main(["horizon", str(tmp_path / "quay" / "dsm.tif"), str(points), "-o", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith("  street: antenna 11.50 m,")
    assert "stands on the DSM cell under it (3.0 m above the ground found)" in lines[1]
    assert "sky-view factor 0.000" in lines[2] and "under the DSM surface there (its sky shut all round)" in lines[2]
