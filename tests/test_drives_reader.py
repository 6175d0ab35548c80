"""Reading real MCAP drives: both decoders round-trip, topics are picked by schema or override."""

from __future__ import annotations

import numpy as np
import pytest

from drives_fixtures import T0_NS, jpeg, write_drive
from geoloc_studio.drives.info import drive_info, scan_drive
from geoloc_studio.drives.reader import CameraInfoMsg, DriveReader, GnssMsg, ImageMsg, ImuMsg
from geoloc_studio.errors import InputError


@pytest.mark.parametrize("encoding", ["ros2", "protobuf", "json"])
def test_round_trip(tmp_path, encoding):
    path = write_drive(tmp_path / f"d_{encoding}.mcap", encoding, n=12)
    msgs = list(DriveReader(path).messages())
    imgs = [m for m in msgs if isinstance(m, ImageMsg)]
    fixes = [m for m in msgs if isinstance(m, GnssMsg)]
    cams = [m for m in msgs if isinstance(m, CameraInfoMsg)]
    assert len(imgs) == len(fixes) == len(cams) == 12
    assert [m.stamp_ns for m in imgs] == [T0_NS + k * 100_000_000 for k in range(12)]
    assert imgs[3].data == jpeg(3)
    assert imgs[3].decode().shape == (48, 64, 3)
    assert imgs[0].log_ns == T0_NS + 20_000_000  # log time kept beside the header stamp
    assert fixes[5].lat_deg == pytest.approx(51.5 + 5e-5) and fixes[5].lon_deg == pytest.approx(-0.1)
    assert fixes[5].covariance_m2[0] == pytest.approx(4e-4)
    assert fixes[5].sigma_h_m == pytest.approx(0.02)
    assert cams[0].K[0, 0] == 525.0 and cams[0].K[1, 2] == 240.0 and (cams[0].width, cams[0].height) == (640, 480)
    if encoding == "ros2":
        assert fixes[0].status == 2  # NavSatStatus.STATUS_GBAS_FIX survives
        imu = [m for m in msgs if isinstance(m, ImuMsg)]
        assert len(imu) == 12 and imu[0].accel_m_s2[2] == pytest.approx(9.81)
    else:
        assert fixes[0].status == 0  # LocationFix carries no status: a fix with a known covariance


def test_no_fix_round_trips(tmp_path):
    st = [2, -1, 0, 1]
    for enc in ("ros2", "protobuf"):
        path = write_drive(tmp_path / f"s_{enc}.mcap", enc, n=4, status=st,
                           latlon=[(51.5, -0.1), (float("nan"), float("nan")), (51.5, -0.1), (51.5, -0.1)])
        fixes = list(DriveReader(path).messages(("gnss",)))
        got = [f.status for f in fixes]
        assert got == (st if enc == "ros2" else [0, -1, 0, 0])
        assert not fixes[1].valid and fixes[0].valid


def test_raw_image_decodes(tmp_path):
    from geoloc_studio.drives.write import DriveWriter

    img = np.random.default_rng(1).integers(0, 255, (6, 8, 3), dtype=np.uint8)
    for enc in ("ros2", "protobuf"):
        path = tmp_path / f"raw_{enc}.mcap"
        with DriveWriter(path, enc) as w:
            w.raw_image(T0_NS, img)
        (m,) = list(DriveReader(path).messages(("image",)))
        assert not m.compressed and np.array_equal(m.decode(), img)


def test_auto_topics_and_override(tmp_path):
    from geoloc_studio.drives.write import DriveWriter

    path = tmp_path / "two_cams.mcap"
    with DriveWriter(path, "ros2") as w:
        for k in range(5):
            t = T0_NS + k * 100_000_000
            w.compressed_image(t, jpeg(k), topic="/front/image/compressed")
            w.compressed_image(t, jpeg(k + 100), topic="/rear/image/compressed")
            w.navsat_fix(t, 51.5, -0.1, 40.0, 2, [1e-4] * 9)
    auto = DriveReader(path)
    imgs = list(auto.messages(("image",)))
    assert {m.topic for m in imgs} == {"/front/image/compressed"}  # first channel of the schema
    over = DriveReader(path, {"image": "/rear/image/compressed"})
    imgs = list(over.messages(("image",)))
    assert {m.topic for m in imgs} == {"/rear/image/compressed"} and imgs[0].data == jpeg(100)
    info = drive_info(path, {"gnss": "/gps/does_not_exist"})
    assert info.topics["gnss"] is None
    assert any("no gnss topic (topic '/gps/does_not_exist' not in the file)" in w for w in info.warnings)


def test_info_summary(tmp_path):
    path = write_drive(tmp_path / "d.mcap", "ros2", n=21)
    info, track = scan_drive(path)
    assert info.image == {"count": 21, "decodable": 21, "width": 64, "height": 48, "format": "jpeg", "rate_hz": 10.0}
    assert info.duration_s == pytest.approx(2.0)
    assert info.gnss["status"] == {"GBAS/RTK": 21} and info.gnss["rate_hz"] == 10.0
    assert info.camera["fx"] == 525.0
    assert info.start_utc == "2022-02-04T09:00:00.000Z"
    assert info.warnings == [] and info.complete and info.has_summary
    assert {c["topic"]: c["messages"] for c in info.channels}["/imu/data"] == 21
    assert len(track.frame_stamp_ns) == 21 and len(track.fix_stamp_ns) == 21


def test_not_mcap(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"hello world, not an mcap")
    with pytest.raises(InputError, match="not an MCAP file"):
        DriveReader(p)
    with pytest.raises(InputError, match="not found"):
        DriveReader(tmp_path / "missing.mcap")
