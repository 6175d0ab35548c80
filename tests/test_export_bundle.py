"""`export --format bundle` and `import-bundle`: a real zip round trip, and every way a hostile or
damaged archive (zip or tar) is refused before anything is written."""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import tarfile
import zipfile
from pathlib import Path

import pytest

from export_fixtures import SETS, forecast, make_project, write_pack, write_qa_report
from geoloc_studio.cli.main import main
from geoloc_studio.export import BundleError, import_bundle
from geoloc_studio.mapping.mappack import MapPack
from geoloc_studio.project import Project

pytestmark = pytest.mark.skipif(not SETS, reason="shared element sets not present")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("bundle") / "proj"
    make_project(root, "EPSG:27700", 530000.0, 181000.0)
    project = forecast(root)
    seg = next(s for s in project.model.segments if s.mode == "visual")
    write_pack(project, seg.id, 530000.0, 181000.0)
    write_qa_report(project, {seg.id: "ready"})
    rel = root / "qa" / "relocalise"
    rel.mkdir(parents=True)
    (rel / f"{seg.id}--survey.json").write_text(json.dumps({"segment": seg.id, "summary": {"success_rate": 1.0}}))
    out = tmp_path_factory.mktemp("bundle-out")
    archive = out / "deliver.zip"
    assert main(["export", str(root), "--format", "bundle", "-o", str(archive)]) == 0
    return {"root": root, "seg": seg, "archive": archive, "out": out}


def test_bundle_holds_everything_with_checksums(built):
    with zipfile.ZipFile(built["archive"]) as z:
        names = z.namelist()
        manifest = json.loads(z.read("MANIFEST.json"))
    seg = built["seg"].id
    assert names[0] == "MANIFEST.json"
    assert {"project.toml", "route.geojson", "qa/report.json", f"qa/relocalise/{seg}--survey.json",
            f"maps/{seg}/manifest.json"} <= set(names)
    assert set(manifest["files"]) == set(names) - {"MANIFEST.json"}
    assert manifest["qa"]["verdict"] == "ready" and [p["segment"] for p in manifest["packs"]] == [seg]
    assert manifest["missing_packs"] == []


def test_import_round_trip(built, tmp_path, capsys):
    dest = tmp_path / "imported"
    assert main(["import-bundle", str(built["archive"]), str(dest)]) == 0
    out = capsys.readouterr().out
    assert "verified" in out and "QA verdict: ready" in out
    project = Project.load(dest)
    assert project.model.name == Project.load(built["root"]).model.name
    pack = MapPack.open(dest / "maps" / built["seg"].id)  # every checksum verified again
    assert pack.manifest["counts"]["points"] > 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp folder left


def _rewrite_zip(src: Path, dst: Path, change=None, add: dict | None = None, drop=()):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename in drop:
                continue
            data = zin.read(info)
            if change and info.filename == change[0]:
                data = change[1](data)
            zout.writestr(info, data)
        for name, data in (add or {}).items():
            zout.writestr(name, data)
    return dst


def _refused(archive: Path, folder: Path, match: str):
    with pytest.raises(BundleError, match=match):
        import_bundle(archive, folder)
    assert not folder.exists()
    assert not [p for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}")]


def test_tampered_member_is_refused(built, tmp_path):
    seg = built["seg"].id
    name = next(n for n in zipfile.ZipFile(built["archive"]).namelist() if n.startswith(f"maps/{seg}/tiles/"))
    bad = _rewrite_zip(built["archive"], tmp_path / "t.zip", change=(name, lambda d: d[:-1] + bytes([d[-1] ^ 1])))
    _refused(bad, tmp_path / "p", "does not match its checksum")
    grown = _rewrite_zip(built["archive"], tmp_path / "g.zip", change=("project.toml", lambda d: d + b"\n"))
    _refused(grown, tmp_path / "p", "manifest says")


def test_unlisted_missing_absolute_and_dotdot_members(built, tmp_path):
    _refused(_rewrite_zip(built["archive"], tmp_path / "a.zip", add={"extra.txt": b"hi"}), tmp_path / "p",
             "not in the manifest")
    _refused(_rewrite_zip(built["archive"], tmp_path / "b.zip", drop=("route.geojson",)), tmp_path / "p",
             "missing: route.geojson")
    _refused(_rewrite_zip(built["archive"], tmp_path / "c.zip", add={"/etc/evil": b"x"}), tmp_path / "p",
             "absolute path")
    _refused(_rewrite_zip(built["archive"], tmp_path / "d.zip", add={"maps/../../evil": b"x"}), tmp_path / "p",
             r"contains '\.\.'")
    manifest = json.loads(zipfile.ZipFile(built["archive"]).read("MANIFEST.json"))
    manifest["format"] = "something-else"
    _refused(_rewrite_zip(built["archive"], tmp_path / "e.zip", change=("MANIFEST.json", lambda d: json.dumps(manifest).encode())),
             tmp_path / "p", "not a geoloc-studio bundle manifest")
    assert not (tmp_path.parent / "evil").exists()


def test_a_member_that_is_also_a_folder_is_refused_by_name(built, tmp_path):
    """'maps' as a file beside 'maps/<seg>/...': listed with its right checksum, so only the
    name clash is wrong; it is named, not an OS error about a temporary folder."""
    manifest = json.loads(zipfile.ZipFile(built["archive"]).read("MANIFEST.json"))
    manifest["files"]["maps"] = {"sha256": hashlib.sha256(b"x").hexdigest(), "bytes": 1}
    archive = _rewrite_zip(built["archive"], tmp_path / "clash.zip", add={"maps": b"x"},
                           change=("MANIFEST.json", lambda d: json.dumps(manifest).encode()))
    _refused(archive, tmp_path / "p", "member\\(s\\) maps are both a file and a folder")


def _tar_from_zip(src: Path, dst: Path, extra: list[tarfile.TarInfo]):
    with zipfile.ZipFile(src) as z, tarfile.open(dst, "w:gz") as t:
        for name in z.namelist():
            data = z.read(name)
            info = tarfile.TarInfo(name)
            info.size = len(data)
            t.addfile(info, io.BytesIO(data))
        for info in extra:
            t.addfile(info)
    return dst


def _link(name: str, target: str, kind=tarfile.SYMTYPE) -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.type, info.linkname = kind, target
    return info


def test_tar_bundle_and_its_links(built, tmp_path):
    good = _tar_from_zip(built["archive"], tmp_path / "ok.tar.gz", [])
    result = import_bundle(good, tmp_path / "from-tar")
    assert (tmp_path / "from-tar" / "project.toml").is_file() and result.files > 5
    _refused(_tar_from_zip(built["archive"], tmp_path / "s.tar.gz", [_link("maps/x", "../../../etc/passwd")]),
             tmp_path / "p", "link pointing outside the folder")
    _refused(_tar_from_zip(built["archive"], tmp_path / "a.tar.gz", [_link("maps/y", "/etc/passwd")]),
             tmp_path / "p", "link pointing outside the folder")
    _refused(_tar_from_zip(built["archive"], tmp_path / "h.tar.gz", [_link("evil", "../x", tarfile.LNKTYPE)]),
             tmp_path / "p", "link pointing outside the folder")
    _refused(_tar_from_zip(built["archive"], tmp_path / "i.tar.gz", [_link("maps/z", "../project.toml")]),
             tmp_path / "p", "bundles hold regular files only")
    fifo = tarfile.TarInfo("qa/pipe")
    fifo.type = tarfile.FIFOTYPE
    _refused(_tar_from_zip(built["archive"], tmp_path / "f.tar.gz", [fifo]), tmp_path / "p", "not a regular file")


def test_zip_symlink_member(built, tmp_path):
    bad = tmp_path / "l.zip"
    shutil.copy(built["archive"], bad)
    info = zipfile.ZipInfo("maps/link")
    info.external_attr = (0o120777 << 16)
    with zipfile.ZipFile(bad, "a") as z:
        z.writestr(info, "../../outside")
    _refused(bad, tmp_path / "p", "link pointing outside the folder")


def test_import_never_touches_an_existing_folder(built, tmp_path, capsys):
    dest = tmp_path / "busy"
    dest.mkdir()
    (dest / "mine.txt").write_text("keep")
    assert main(["import-bundle", str(built["archive"]), str(dest)]) == 1
    assert "exists and is not an empty folder" in capsys.readouterr().err
    assert os.listdir(dest) == ["mine.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["import-bundle", str(built["archive"]), str(empty)]) == 0
    assert (empty / "project.toml").is_file()


def test_not_an_archive(tmp_path):
    junk = tmp_path / "junk.zip"
    junk.write_bytes(b"not an archive at all")
    _refused(junk, tmp_path / "p", "not a zip or tar archive")
