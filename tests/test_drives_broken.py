"""Broken recordings are read up to the damage and reported, never a crash."""

from __future__ import annotations

import re

from drives_fixtures import T0_NS, write_drive
from geoloc_studio.drives.info import drive_info
from geoloc_studio.drives.reader import DriveReader, GnssMsg, ImageMsg


def _chunks(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [(c.chunk_start_offset, c.chunk_length) for c in make_reader(f).get_summary().chunk_indexes]


def test_truncated_file(tmp_path):
    path = write_drive(tmp_path / "t.mcap", n=60)
    data = path.read_bytes()
    cut = int(len(data) * 0.6)
    path.write_bytes(data[:cut])
    rd = DriveReader(path)
    fixes = list(rd.messages(("gnss",)))
    assert 10 < len(fixes) < 60
    assert [f.stamp_ns for f in fixes] == [T0_NS + k * 100_000_000 for k in range(len(fixes))]
    (w,) = [w for w in rd.report.warnings if "truncated" in w]
    off = int(re.search(r"offset (\d+) of (\d+)", w).group(1))
    assert 0 < off <= cut and f"of {cut}" in w
    assert not rd.report.complete


def test_damaged_chunk_is_skipped(tmp_path):
    path = write_drive(tmp_path / "c.mcap", n=60)
    chunks = _chunks(path)
    assert len(chunks) > 4
    start, length = chunks[2]
    data = bytearray(path.read_bytes())
    for i in range(start + 60, start + length - 10, 7):
        data[i] ^= 0x5A
    path.write_bytes(bytes(data))
    rd = DriveReader(path)
    fixes = list(rd.messages(("gnss",)))
    damaged = [w for w in rd.report.warnings if "damaged chunk" in w]
    assert damaged == [w for w in damaged if f"offset {start} " in w] and len(damaged) == 1
    assert 30 < len(fixes) < 60  # the chunks after the damaged one are still read
    assert fixes[-1].stamp_ns == T0_NS + 59 * 100_000_000
    assert rd.report.complete


def test_no_summary_scanned_linearly(tmp_path):
    path = write_drive(tmp_path / "n.mcap", "json", n=15, summary=False)
    info = drive_info(path)
    assert info.has_summary is False
    assert any("no summary/index section; scanned linearly" in w for w in info.warnings)
    assert info.gnss["count"] == 15 and info.image["decodable"] == 15


def test_missing_topics(tmp_path):
    only_gnss = write_drive(tmp_path / "g.mcap", n=5, images=False)
    info = drive_info(only_gnss)
    assert info.topics["image"] is None and info.gnss["count"] == 5
    assert any("no image topic" in w for w in info.warnings)
    no_gnss = write_drive(tmp_path / "i.mcap", n=5, gnss=False)
    info = drive_info(no_gnss)
    assert any("no gnss topic" in w for w in info.warnings) and info.image["count"] == 5


def test_undecodable_images_counted(tmp_path):
    path = write_drive(tmp_path / "b.mcap", n=10, bad_images=(2, 5, 6))
    info = drive_info(path)
    assert info.image["count"] == 10 and info.image["decodable"] == 7
    assert f"{path}: topic /camera/image/compressed: 3 of 10 messages do not decode" in info.warnings
    imgs = list(DriveReader(path).messages(("image",)))
    assert [m.decode() is None for m in imgs].count(True) == 3


def test_non_monotonic_and_missing_stamps(tmp_path):
    stamps = [T0_NS + k * 100_000_000 for k in range(10)]
    stamps[4], stamps[7] = stamps[2], stamps[1]  # two stamps go backwards
    path = write_drive(tmp_path / "m.mcap", n=10, stamps_ns=stamps, zero_stamps=(9,))
    rd = DriveReader(path)
    fixes = [m for m in rd.messages(("gnss",)) if isinstance(m, GnssMsg)]
    assert fixes[9].stamp_ns == stamps[9] + 5_000_000  # header stamp 0 -> the log time
    info = drive_info(path)
    assert f"{path}: topic /gnss/fix: 2 stamps go backwards" in info.warnings
    assert f"{path}: topic /gnss/fix: 1 messages without a header stamp (log time used)" in info.warnings


def test_cli_info_exit_codes(tmp_path, capsys):
    from geoloc_studio.cli.main import main

    good = write_drive(tmp_path / "ok.mcap", n=5)
    assert main(["drive", "info", str(good)]) == 0
    out = capsys.readouterr().out
    assert "5 fixes on /gnss/fix" in out and "64x48 jpeg" in out
    bad = write_drive(tmp_path / "bad.mcap", n=5, bad_images=(1,))
    assert main(["drive", "info", str(bad), "--json"]) == 1
    assert '"decodable": 4' in capsys.readouterr().out
    (tmp_path / "junk.mcap").write_bytes(b"junk")
    assert main(["drive", "info", str(tmp_path / "junk.mcap")]) == 1
    assert "not an MCAP file" in capsys.readouterr().err
    assert main(["drive", "info", str(good), "--topic", "camera=/x"]) == 2
    assert isinstance(ImageMsg, type)
