"""The forecast's inputs hash reads each input file once: later hashes take its digest from
``cache/input_digests.json`` while the file's device, inode, size and times are unchanged."""

from __future__ import annotations

import json
import os

from geoloc_studio.forecast import inputs
from geoloc_studio.project import Project


def _reads(monkeypatch) -> list[str]:
    """The files whose bytes the inputs hash reads (the real sha256_file, counted)."""
    seen: list[str] = []
    real = inputs.sha256_file

    def counted(path):
        seen.append(os.path.basename(path))
        return real(path)

    monkeypatch.setattr(inputs, "sha256_file", counted)
    return seen


def test_an_unchanged_input_is_read_once_and_a_rewritten_one_again(small_project, monkeypatch):
    monkeypatch.setattr(inputs, "SETTLED_S", 0.0)
    reads = _reads(monkeypatch)
    project = Project.load(small_project)
    first = inputs.inputs_hash(project)
    n_files = len(reads)
    assert n_files >= 3 and "dsm.tif" in reads
    kept = json.loads((small_project / "cache" / inputs.DIGESTS_FILE).read_text())
    assert len(kept) == n_files

    reads.clear()
    assert inputs.inputs_hash(Project.load(small_project)) == first
    assert reads == []  # every digest from the memo

    # The DSM rewritten with other bytes of the same size, its modification time put back: the
    # change time moved, so it is read again and the key changes (the cache no longer fits).
    dsm = small_project / "dsm.tif"
    st = dsm.stat()
    data = bytearray(dsm.read_bytes())
    data[-1] ^= 0xFF
    dsm.write_bytes(bytes(data))
    os.utime(dsm, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert dsm.stat().st_size == st.st_size and dsm.stat().st_mtime_ns == st.st_mtime_ns
    reads.clear()
    assert inputs.inputs_hash(Project.load(small_project)) != first
    assert reads == ["dsm.tif"]


def test_a_file_changed_just_before_it_was_read_is_read_again_next_time(small_project, monkeypatch):
    # A file rewritten within one timestamp tick of being read would keep its times: a digest is
    # kept only for a file that had not changed for SETTLED_S before it was read.
    for f in small_project.iterdir():
        if f.is_file():
            os.utime(f)  # changed just now
    reads = _reads(monkeypatch)
    inputs.inputs_hash(Project.load(small_project))
    n_files = len(reads)
    assert not (small_project / "cache" / inputs.DIGESTS_FILE).exists()
    reads.clear()
    inputs.inputs_hash(Project.load(small_project))
    assert len(reads) == n_files


def test_a_damaged_or_foreign_digest_file_is_not_trusted(small_project, monkeypatch):
    monkeypatch.setattr(inputs, "SETTLED_S", 0.0)
    project = Project.load(small_project)
    truth = inputs.inputs_hash(project)
    memo = small_project / "cache" / inputs.DIGESTS_FILE
    kept = json.loads(memo.read_text())
    dsm_key = next(k for k in kept if k.endswith("dsm.tif"))
    for text in ("{not json", "[1, 2]", json.dumps({dsm_key: "abc"}), json.dumps({dsm_key: [[0, 0, 0, 0, 0], "f" * 64]}),
                 "\udcff"):
        memo.write_text(text, errors="surrogateescape")
        assert inputs.inputs_hash(project) == truth, text
    # A digest kept for another file's identity (a copy of the project elsewhere) is not used.
    memo.write_text(json.dumps({dsm_key: [[*kept[dsm_key][0][:2], 1, 2, 3], "0" * 64]}))
    assert inputs.inputs_hash(project) == truth
