"""The sample-drive generator: frame windows, GNSS that follows a forecast, parallel rendering
that does not change a byte, and a written drive that reads back truthfully."""

from __future__ import annotations

import functools
from datetime import UTC, datetime
from types import SimpleNamespace

import numpy as np
import pytest

from geoloc_samples import drives as sd
from geoloc_samples.render import Lighting, cam_from_world, demo_scene
from geoloc_studio.project import Segment

T0 = datetime(2022, 2, 4, 9, 40, tzinfo=UTC)


def _forecast(chainage_m: np.ndarray, usable: np.ndarray, pdop: np.ndarray, blocked: np.ndarray | None = None):
    """A forecast's arrays (samples x one 24 h span of 5-min epochs), constant in time."""
    times = np.arange(np.datetime64("2022-02-04T06:00:00"), np.datetime64("2022-02-05T06:00:01"), np.timedelta64(300, "s"))
    e = len(times)
    tile = lambda a: np.repeat(np.asarray(a)[:, None], e, axis=1)
    blocked = np.zeros_like(usable) if blocked is None else blocked
    return SimpleNamespace(chainage_m=chainage_m, n_samples=len(chainage_m), times_utc=times.astype("datetime64[s]"),
                           usable=tile(usable).astype(np.int16), blocked=tile(blocked).astype(np.int16),
                           pdop=tile(pdop).astype(np.float32))


def test_frame_windows_cover_visual_segments_and_merge():
    segs = [Segment(id="a", start_m=867.5, end_m=1477.5), Segment(id="b", start_m=1577.5, end_m=1797.5),
            Segment(id="c", start_m=2500.0, end_m=2600.0, mode="gnss")]
    assert sd.frame_windows(segs, 40.0) == [(827.5, 1517.5), (1537.5, 1837.5)]
    assert sd.frame_windows(segs, 60.0) == [(807.5, 1857.5)]  # the 100 m gap is shorter than 2 x 60 m
    assert sd.frame_windows([segs[2]], 60.0) == []
    # --segment b: only b's window, however near a is
    assert sd.frame_windows(sd.chosen_segments(segs, ["b"], "p.toml"), 60.0) == [(1517.5, 1857.5)]
    from geoloc_studio.errors import InputError

    with pytest.raises(InputError, match=r"p.toml: no visual segment c, zz \(visual segments: a, b\)"):
        sd.chosen_segments(segs, ["c", "zz"], "p.toml")


def test_gnss_follows_the_forecast():
    route = np.column_stack([np.zeros(61), np.arange(0.0, 601.0, 10.0)])
    spec = sd.DriveSpec("t", T0, 0.0, Lighting(), seed=3)
    traj = sd.trajectory(route, spec)
    ch = np.arange(0.0, 601.0, 5.0)
    canyon = (ch >= 200) & (ch < 400)
    fc = _forecast(ch, np.where(canyon, 2, 22), np.where(canyon, np.inf, 1.2), np.where(canyon, 20, 0))
    g = sd.gnss_fixes(traj, fc, T0, seed=3)
    c = traj["chainage_m"]
    open_before = (c < 190) & (traj["t_s"] > 11.0)  # RTK fixes ~10 s after the receiver starts
    inside = (c > 210) & (c < 390)
    assert (g["status"][open_before] == 2).mean() > 0.95
    assert (g["status"][inside] == -1).all()
    assert np.isnan(g["sigma_h_m"][inside]).all()
    # RTK needs ~10 s of tracking after the outage: float first, then RTK again
    t_exit = traj["t_s"][np.argmax(c >= 405)]
    just_after = (traj["t_s"] > t_exit) & (traj["t_s"] < t_exit + 5)
    assert (g["status"][just_after] == 1).all()
    assert (g["status"][traj["t_s"] > t_exit + 15] == 2).mean() > 0.95
    # the reported sigma is the one the error is drawn with: ~86 % of 2-D errors within 2 sigma
    rtk = g["status"] == 2
    r = np.hypot(g["de_m"][rtk], g["dn_m"][rtk]) / g["sigma_h_m"][rtk]
    assert 0.7 < (r < 2.0).mean() < 0.97
    assert np.median(g["sigma_h_m"][rtk]) < 0.03


def _tasks(name: str, ys, seed: int) -> list[tuple]:
    return [(name, cam_from_world((-1.5, y, 1.6), 0.0), Lighting.noon(), seed + i, 85) for i, y in enumerate(ys)]


def test_parallel_rendering_is_byte_identical():
    scene, _ = demo_scene(1)
    vehicles = {"parked": scene.vehicles, "empty": []}
    make = functools.partial(demo_scene, 1)
    jobs = {"parked": _tasks("parked", (28.0, 50.0, 72.0), 10), "empty": _tasks("empty", (28.0, 50.0, 72.0), 10)}
    out = {}
    for workers in (1, 2):
        with sd.frame_renderer(make, vehicles, workers) as render:
            streams = {k: render(t) for k, t in jobs.items()}
            out[workers] = {k: list(s) for k, s in streams.items()}
    assert out[1] == out[2]
    assert all(j[:2] == b"\xff\xd8" for j in out[1]["parked"])  # JPEG
    assert out[1]["parked"] != out[1]["empty"]  # the parked cars are in the frames


def test_written_drive_reads_back(tmp_path):
    from pyproj import Transformer

    from geoloc_studio.drives.info import drive_info
    from geoloc_studio.mapping.source import read_drive, read_reference

    scene, route = demo_scene(1)
    ch = np.arange(0.0, 241.0, 5.0)
    fc = _forecast(ch, np.where(ch > 120, 3, 20), np.where(ch > 120, np.inf, 1.3))
    spec = sd.DriveSpec("t", T0, -1.5, Lighting.noon(), seed=5, cruise_m_s=9.0)
    plan = sd.plan_drive(spec, scene, route, fc, [(30.0, 34.0)])
    n_img = int(plan.has_image.sum())
    assert 3 <= n_img <= 8
    to_wgs84 = Transformer.from_crs("EPSG:27700", "EPSG:4326", always_xy=True).transform
    # the box street is in local metres: its fixes are written as if it stood on the British National Grid
    shifted = lambda x, y: to_wgs84(x + 530000.0, y + 180000.0)
    with sd.frame_renderer(functools.partial(demo_scene, 1), {"t": scene.vehicles}, 1) as render:
        summary = sd.write_drive(tmp_path / "t.mcap", plan, iter(render(plan.render_tasks(85))), shifted)
    assert summary["frames"] == n_img and summary["epochs"] == len(plan.traj["t_s"])
    info = drive_info(tmp_path / "t.mcap")
    assert not info.warnings
    assert info.image["count"] == n_img and (info.image["width"], info.image["height"]) == (640, 480)
    assert info.gnss["count"] == summary["epochs"]
    assert sum(info.gnss["status"].values()) == summary["epochs"]
    frames, fixes, camera = read_drive(tmp_path / "t.mcap", "EPSG:27700", None, sd.GEOID_ODN_TO_WGS84_M)
    assert (camera.fx_px, camera.cx_px, camera.width_px) == (525.0, 320.0, 640)
    ref = read_reference(sd.gt_path(tmp_path / "t.mcap"))
    assert len(ref) == summary["epochs"]
    good = [(f, i) for i, f in enumerate(fixes) if f.status == 2]
    assert good and all(f.status == -1 for f in fixes if not np.isfinite(f.x_m))
    f, i = good[len(good) // 2]
    # RTK fix ~ the antenna above the camera's ground point (camera 1.6 m, antenna 1.5 m)
    assert np.hypot(f.x_m - 530000.0 - ref[i, 1], f.y_m - 180000.0 - ref[i, 2]) < 0.15
    assert f.z_m == pytest.approx(ref[i, 3] - 0.1, abs=0.2)
    assert [round(fr.stamp_s, 3) for fr in frames] == [round(t, 3) for t in ref[plan.has_image, 0]]
    # wheel odometry at 50 Hz, its distance off the truth's by the drive's tyre-radius scale error
    from geoloc_studio.mapping.source import read_odometry

    odo = read_odometry(tmp_path / "t.mcap")
    assert info.odometry["topic"] == "/odom" and info.odometry["rate_hz"] == pytest.approx(50.0, abs=0.1)
    e = summary["odometry_scale_error"]
    assert 0.005 <= abs(e) <= 0.02
    true_m = np.linalg.norm(np.diff(ref[:, 1:3], axis=0), axis=1).sum()
    assert odo.travel_m[-1] / true_m - 1 == pytest.approx(e, abs=1e-3)


def test_qa_drive_of_a_first_map_has_a_frame_every_third_epoch():
    """A first map's QA drive (generate-sample --segment) is rendered at 3.3 Hz: still ~40 frames per
    100 m to relocalise, a third of the rendering; GNSS keeps its 10 Hz."""
    scene, route = demo_scene(1)
    ch = np.arange(0.0, 241.0, 5.0)
    fc = _forecast(ch, np.full(len(ch), 20), np.full(len(ch), 1.3))
    spec = sd.DriveSpec("qa", T0, 0.6, Lighting.noon(), seed=5, cruise_m_s=9.0)
    full = sd.plan_drive(spec, scene, route, fc, [(40.0, 140.0)])
    thin = sd.plan_drive(spec, scene, route, fc, [(40.0, 140.0)], sd.qa_frame_every(["seg-002"]))
    k = np.flatnonzero(full.has_image)
    assert np.array_equal(np.flatnonzero(thin.has_image), k[k % 3 == 0])
    assert len(thin.traj["t_s"]) == len(full.traj["t_s"])  # every GNSS epoch stays
    assert 100 / 9.0 * 10 / 3 - 1 <= thin.has_image.sum() <= 100 / 9.0 * 10 / 3 + 1  # 37 per 100 m at 9 m/s
    # the frames kept are the same frames (poses, noise seeds) as at the full rate
    kept = {t[3]: t for t in full.render_tasks(85)}
    assert all(np.array_equal(kept[t[3]][1], t[1]) for t in thin.render_tasks(85))
    assert sd.qa_frame_every(None) == 1 and sd.qa_frame_every(["seg-002"], 1) == 1
