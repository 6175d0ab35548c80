"""Wheel odometry in a drive (issue 13, item 2): nav_msgs/Odometry and geometry_msgs/TwistStamped
read from real ROS 2 MCAP (CDR), shown by `drive info` and `check`, hostile or missing topics named
with the file, a drive without them read as before; the sample generator's odometry has the errors
it claims."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drives_fixtures import T0_NS, write_drive
from geoloc_studio.drives.info import format_info, scan_drive
from geoloc_studio.drives.reader import DriveReader, OdometryMsg
from geoloc_studio.errors import InputError
from geoloc_studio.mapping.source import read_odometry


def _drive_with_odometry(path, speeds, kind="odometry", topic=None, n_epochs=10):
    """``write_drive``'s 10 Hz drive plus one odometry message per 20 ms at ``speeds`` (m/s)."""
    from geoloc_studio.drives.write import DriveWriter

    write_drive(path.with_suffix(".base.mcap"), n=n_epochs)
    from mcap.reader import make_reader

    with open(path.with_suffix(".base.mcap"), "rb") as f, DriveWriter(path) as w:
        for schema, channel, msg in make_reader(f).iter_messages(log_time_order=True):
            w.copy_message(schema, channel, msg)
        x = 0.0
        for i, v in enumerate(speeds):
            t = T0_NS + i * 20_000_000
            if kind == "odometry":
                w.odometry(t, [x, 0.0, 0.0], [0, 0, 0, 1], [v, 0.0, 0.0], [0.0, 0.0, 0.01],
                           twist_var=(0.03 ** 2, 0, 0, 0, 0, 0), topic=topic)
            else:
                w.twist(t, [v, 0.0, 0.0], [0.0, 0.0, 0.01], topic=topic)
            x += (v if math.isfinite(v) and v < 100 else 8.0) * 0.02  # the pose stays a pose
    return path


@pytest.mark.parametrize("kind", ["odometry", "twist"])
def test_odometry_and_twist_round_trip_and_give_the_distance(tmp_path, kind):
    path = _drive_with_odometry(tmp_path / "d.mcap", [8.0] * 51, kind)
    msgs = [m for m in DriveReader(path).messages(("odometry",)) if isinstance(m, OdometryMsg)]
    assert len(msgs) == 51 and msgs[3].stamp_ns == T0_NS + 60_000_000
    assert msgs[3].linear_m_s[0] == 8.0 and msgs[3].angular_rad_s[2] == pytest.approx(0.01)
    if kind == "odometry":
        assert msgs[3].position_m[0] == pytest.approx(0.48) and msgs[3].speed_var_m2_s2 == pytest.approx(9e-4)
    else:
        assert msgs[3].position_m is None
    track = read_odometry(path)
    assert track.schema == ("nav_msgs/msg/Odometry" if kind == "odometry" else "geometry_msgs/msg/TwistStamped")
    assert track.travel_m[-1] == pytest.approx(8.0)  # 1 s at 8 m/s
    travel, var, piece = track.at(np.array([T0_NS * 1e-9 + 0.51, T0_NS * 1e-9 + 2.0]))
    assert travel[0] == pytest.approx(4.08) and piece[0] == 0
    assert np.isnan(travel[1]) and piece[1] == -1  # after the last message: no distance
    if kind == "odometry":  # white speed noise: var dt^2 per message, summed
        assert var[0] == pytest.approx(0.03 ** 2 * 0.02 ** 2 * 25.5, rel=0.05)


def test_drive_info_and_check_show_the_odometry(tmp_path):
    path = _drive_with_odometry(tmp_path / "d.mcap", [5.0] * 100)
    info, _track = scan_drive(path)
    assert info.topics["odometry"] == "/odom" and info.odometry["messages"] == 100
    assert info.odometry["travel_m"] == pytest.approx(5.0 * 99 * 0.02)
    text = format_info(info)
    assert "odometry  100 messages on /odom (nav_msgs/msg/Odometry), 50.00 Hz, 9.9 m travelled" in text
    assert "imu       10 samples on /imu/data" in text
    # a drive without odometry is read as before, and says the topic is optional
    plain, _ = scan_drive(write_drive(tmp_path / "plain.mcap", n=5))
    assert plain.odometry is None and not plain.warnings
    assert "odometry  none (optional" in format_info(plain)
    assert read_odometry(tmp_path / "plain.mcap") is None


def test_check_reports_each_drive_odometry(tmp_path):
    from geoloc_samples.street_project import write_street_project
    from geoloc_studio.mapping.source import odometry_findings
    from geoloc_studio.project import Project

    write_street_project(tmp_path, name="p", crs="EPSG:27700", route_xy_m=[[530000.0, 180000.0], [530100.0, 180000.0]],
                         segment={"id": "s", "start_m": 10.0, "end_m": 50.0}, elements=["tle.txt"],
                         forecast={"margin_m": 5.0})
    (tmp_path / "drives").mkdir()
    _drive_with_odometry(tmp_path / "drives" / "mapping.mcap", [5.0] * 60)
    write_drive(tmp_path / "drives" / "qa.mcap", n=5)

    msgs = [f.message for f in odometry_findings(Project.load(tmp_path))]
    assert msgs[0] == "mapping: wheel odometry on /odom (nav_msgs/msg/Odometry, 50 Hz, 6 m)"
    assert msgs[1].startswith("qa: no wheel odometry topic (optional")


def test_hostile_odometry_is_counted_named_and_refused(tmp_path):
    speeds = [8.0] * 10 + [float("nan"), 1e6] + [8.0] * 10
    path = _drive_with_odometry(tmp_path / "h.mcap", speeds)
    info, _ = scan_drive(path)
    assert any("topic /odom: 2 of 22 messages hold impossible values" in w and str(path) in w for w in info.warnings)
    assert read_odometry(path).travel_m[-1] == pytest.approx(8.0 * 21 * 0.02)  # the 60 ms gap they leave is bridged
    bad = _drive_with_odometry(tmp_path / "bad.mcap", [1e6] * 5)
    with pytest.raises(InputError, match=r"bad\.mcap: odometry topic /odom: 0 usable of 5 messages \(5 hold impossible "
                                         r"values \(first: odometry speed 1e\+06 m/s"):
        read_odometry(bad)
    # a topic the project names but the file lacks
    with pytest.raises(InputError, match=r"h\.mcap: odometry topic '/wheel' is not in the file \(topics: .*/odom"):
        read_odometry(path, {"odometry": "/wheel"})
    # a topic of another kind named as odometry: its messages do not decode as odometry
    with pytest.raises(InputError, match=r"h\.mcap: odometry topic /gnss/fix: 0 usable of 10 messages \(10 do not decode"):
        read_odometry(path, {"odometry": "/gnss/fix"})


def test_a_gap_breaks_the_distance(tmp_path):
    from geoloc_studio.drives.odometry import odometry_track

    def msg(t_s, v):
        return OdometryMsg("/odom", int(T0_NS + t_s * 1e9), np.array([v, 0, 0.0]), np.zeros(3), None, None, 0.0)
    msgs = [msg(0.02 * i, 4.0) for i in range(11)] + [msg(1.2 + 0.02 * i, 4.0) for i in range(11)]
    track = odometry_track(msgs, "geometry_msgs/msg/TwistStamped")
    assert track.piece[-1] == 1 and track.travel_m[-1] == pytest.approx(2 * 4.0 * 0.2)  # nothing across the 1 s gap
    t0 = T0_NS * 1e-9
    travel, _v, piece = track.at(np.array([t0 + 0.1, t0 + 0.7, t0 + 1.3]))
    assert piece.tolist() == [0, -1, 1] and np.isnan(travel[1])


def test_sample_wheel_odometry_has_the_errors_it_claims():
    from geoloc_samples.odometry import wheel_odometry

    t = np.arange(0.0, 60.0, 0.1)
    xy = np.stack([8.0 * t, 20.0 * np.sin(t / 10.0)], 1)  # a gentle S at ~8 m/s
    odo = wheel_odometry(t, xy, seed=3)
    e = float(odo["scale_error"])
    assert 0.005 <= abs(e) <= 0.02
    true_m = np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()
    measured_m = np.sum(0.5 * (odo["speed_m_s"][1:] + odo["speed_m_s"][:-1]) * 0.02)
    assert measured_m / true_m - 1 == pytest.approx(e, abs=5e-4)  # the scale error, and little else over 480 m
    assert len(odo["t_s"]) == 59.9 * 50 + 1  # 50 Hz over the truth's span
    # the integrated heading drifts with the yaw-rate bias: 60 s x 0.05-0.15 deg/s
    heading = np.unwrap(np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0])))
    drift_deg = math.degrees(odo["yaw_rad"][-1] - (np.interp(odo["t_s"][-1], t, heading) - heading[0]))
    assert 2.5 <= abs(drift_deg) <= 9.5
