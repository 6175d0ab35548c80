"""Bundle: a project's deliverables in one zip, with a manifest of checksums; and its import.

Members: ``project.toml``, the route file, every verified map pack (``maps/<segment>/...``), the
QA report (``qa/report.json``) and the saved relocalisation runs (``qa/relocalise/*.json``),
and ``MANIFEST.json`` (first) listing every other member with its SHA-256 and size.

:func:`import_bundle` trusts nothing in the archive: every member must be a regular file with a
plain relative name, listed in the manifest with the right size and checksum; absolute names,
``..``, links (those leading out of the folder are named as such), devices and unlisted members
are refused before anything is written, and the folder appears only once all is verified.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import os
import shutil
import stat
import tarfile
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from geoloc_studio import __version__
from geoloc_studio.errors import InputError
from geoloc_studio.export.registry import Exporter
from geoloc_studio.fsutil import current_umask

FORMAT = "geoloc-studio-bundle"
SCHEMA_VERSION = 1
MANIFEST = "MANIFEST.json"


class BundleError(InputError):
    """A bundle that cannot be trusted or imported."""


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def members(ctx) -> tuple[dict[str, bytes], dict]:
    """The files to bundle (archive name -> bytes) and the manifest's summary part."""
    root = ctx.root
    files: dict[str, bytes] = {"project.toml": ctx.project.file.read_bytes()}
    route = ctx.project.resolve(ctx.project.model.inputs.route.path)
    rel = Path(os.path.relpath(route, root))
    if rel.parts and rel.parts[0] != ".." and route.is_file():
        files[rel.as_posix()] = route.read_bytes()
    else:
        ctx.warnings.append(f"the route {route} lies outside the project folder: not bundled")
    packs = []
    for st in ctx.exportable_packs():
        pack_dir = root / st.pack.path
        names = [*sorted(st.pack.manifest["files"]), "manifest.json"]
        for name in names:
            files[f"{st.pack.path}/{name}"] = (pack_dir / name).read_bytes()
        m = st.pack.manifest
        packs.append({"segment": st.id, "path": st.pack.path, "manifest_sha256": st.pack.manifest_sha256,
                      "points": m["counts"]["points"], "bytes": m["bytes"]["total"], "created_utc": m.get("created_utc"),
                      "qa_verdict": st.qa_verdict or None})
    missing = [{"segment": s.id, "status": s.pack.status, "detail": s.pack.detail}
               for s in ctx.stretches if s.mode == "visual" and not s.pack.usable]
    qa = None
    if ctx.qa_report is not None:
        files[ctx.qa_report_path.relative_to(root).as_posix()] = ctx.qa_report_path.read_bytes()
        qa = {"path": ctx.qa_report_path.relative_to(root).as_posix(), "verdict": ctx.qa_report.get("verdict")}
        for run in sorted((root / "qa" / "relocalise").glob("*.json")):
            files[run.relative_to(root).as_posix()] = run.read_bytes()
    notes = [] if qa else ["bundled without a QA report (--allow-incomplete): run `geoloc-studio qa` on the project"]
    notes += [f"segment {m['segment']}: no map pack in this bundle ({m['status']}, --allow-incomplete)" for m in missing]
    summary = {"packs": packs, "missing_packs": missing, "qa": qa, "notes": notes}
    return files, summary


def manifest_for(ctx, files: dict[str, bytes], summary: dict) -> dict:
    return {
        "format": FORMAT, "schema_version": SCHEMA_VERSION,
        "created_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "software": {"name": "geoloc-studio", "version": __version__},
        "project": {"name": ctx.project.model.name, "crs": ctx.crs},
        **summary,
        "files": {name: {"sha256": _sha256(data), "bytes": len(data)} for name, data in sorted(files.items())},
    }


def write(ctx, out, options: dict) -> list[str]:
    files, summary = members(ctx)
    manifest = manifest_for(ctx, files, summary)
    stamp = dt.datetime.fromisoformat(manifest["created_utc"]).timetuple()[:6]
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as z:
        for name, data in [(MANIFEST, (json.dumps(manifest, indent=1) + "\n").encode()), *sorted(files.items())]:
            info = zipfile.ZipInfo(name, date_time=stamp)
            info.external_attr = (stat.S_IFREG | 0o644) << 16
            # .pcd / .npy compress poorly and are the bulk: store them, deflate the text
            info.compress_type = zipfile.ZIP_STORED if name.endswith((".pcd", ".npy", ".npz")) else zipfile.ZIP_DEFLATED
            z.writestr(info, data)
    total = sum(len(v) for v in files.values())
    qa = summary["qa"]
    return [f"bundle: {len(files) + 1} members ({total / 1e6:.2f} MB before compression), "
            f"{len(summary['packs'])} map pack(s), QA verdict: {qa['verdict'] if qa else 'no QA report'}"]


EXPORTER = Exporter(name="bundle", description="zip of the project file, map packs and QA report with a manifest",
                    write=write, suffix=".zip", binary=True, needs=("forecast", "packs", "qa"))


# -- import --------------------------------------------------------------------------------
@dataclass
class _Member:
    name: str
    size: int
    kind: str  # "file", "dir", "symlink", "hardlink", "other"
    link: str = ""
    handle: object = field(default=None, repr=False)


@dataclass
class ImportResult:
    folder: Path
    files: int
    bytes: int
    manifest: dict


def _safe_name(archive: Path, name: str) -> PurePosixPath:
    """The member's relative path, or a BundleError for anything that could land outside."""
    if not name or "\x00" in name:
        raise BundleError(f"{archive}: a member has an empty or NUL-containing name", archive)
    if "\\" in name:
        raise BundleError(f"{archive}: member {name!r} uses backslashes; refused", archive)
    p = PurePosixPath(name)
    if p.is_absolute() or (p.parts and p.parts[0].endswith(":")):
        raise BundleError(f"{archive}: member {name!r} has an absolute path; refused", archive)
    if ".." in p.parts:
        raise BundleError(f"{archive}: member {name!r} contains '..'; refused", archive)
    parts = [q for q in p.parts if q != "."]
    if not parts:
        raise BundleError(f"{archive}: member {name!r} names no file", archive)
    return PurePosixPath(*parts)


def _link_escapes(name: PurePosixPath, target: str, hard: bool) -> bool:
    """Would a link at ``name`` pointing to ``target`` reach outside the extraction folder?"""
    t = PurePosixPath(target)
    if t.is_absolute():
        return True
    depth = 0
    for part in (t.parts if hard else (*name.parent.parts, *t.parts)):
        if part == "..":
            depth -= 1
            if depth < 0:
                return True
        elif part != ".":
            depth += 1
    return False


def _read_members(archive: Path):
    """(members, reader) of a zip or tar archive; reader(member) -> bytes."""
    if zipfile.is_zipfile(archive):
        z = zipfile.ZipFile(archive)
        out = []
        for info in z.infolist():
            ftype = stat.S_IFMT((info.external_attr >> 16) & 0xFFFF)  # 0: no Unix type recorded
            if info.is_dir():
                kind = "dir"
            elif ftype == stat.S_IFLNK:
                kind = "symlink"
            elif ftype not in (0, stat.S_IFREG):
                kind = "other"
            else:
                kind = "file"
            m = _Member(info.filename, info.file_size, kind, handle=info)
            if kind == "symlink":
                m.link = z.read(info).decode("utf-8", "replace")
            out.append(m)
        return out, (lambda m: z.read(m.handle)), z
    try:
        t = tarfile.open(archive)  # noqa: SIM115 - closed by the caller, which holds it with the zip handle
    except (tarfile.TarError, OSError) as exc:
        raise BundleError(f"{archive}: not a zip or tar archive ({exc})", archive) from None
    out = []
    for info in t.getmembers():
        kind = ("file" if info.isreg() else "dir" if info.isdir() else "symlink" if info.issym()
                else "hardlink" if info.islnk() else "other")
        out.append(_Member(info.name, info.size, kind, link=info.linkname, handle=info))
    return out, (lambda m: t.extractfile(m.handle).read()), t


def import_bundle(archive: str | os.PathLike, folder: str | os.PathLike) -> ImportResult:
    """Verify ``archive`` completely, then unpack it as a new project folder ``folder``."""
    archive, folder = Path(archive), Path(os.path.abspath(folder))
    if not archive.is_file():
        raise BundleError(f"{archive}: no such bundle file", archive)
    if folder.exists() and (not folder.is_dir() or folder.is_symlink() or any(folder.iterdir())):
        raise BundleError(f"{folder}: exists and is not an empty folder; import into a new folder", folder)
    if not folder.parent.is_dir():
        raise BundleError(f"{folder}: the folder {folder.parent} does not exist", folder)
    try:
        entries, read, handle = _read_members(archive)
    except (zipfile.BadZipFile, OSError) as exc:
        raise BundleError(f"{archive}: unreadable archive ({exc})", archive) from None
    with handle:
        files: dict[PurePosixPath, _Member] = {}
        for m in entries:
            name = _safe_name(archive, m.name)
            if m.kind in ("symlink", "hardlink"):
                if _link_escapes(name, m.link, m.kind == "hardlink"):
                    raise BundleError(f"{archive}: member {m.name!r} is a link pointing outside the folder "
                                      f"({m.link!r}); refused", archive)
                raise BundleError(f"{archive}: member {m.name!r} is a link ({m.link!r}); bundles hold regular files "
                                  f"only; refused", archive)
            if m.kind == "other":
                raise BundleError(f"{archive}: member {m.name!r} is not a regular file (device, FIFO...); refused",
                                  archive)
            if m.kind == "dir":
                continue
            if name in files:
                raise BundleError(f"{archive}: member {m.name!r} appears twice; refused", archive)
            files[name] = m
        folders = {parent for name in files for parent in name.parents}
        clash = sorted(str(n) for n in files if n in folders)
        if clash:
            raise BundleError(f"{archive}: member(s) {', '.join(clash)} are both a file and a folder; refused", archive)
        mkey = PurePosixPath(MANIFEST)
        if mkey not in files:
            raise BundleError(f"{archive}: no {MANIFEST}; not a geoloc-studio bundle", archive)
        try:
            manifest = json.loads(read(files.pop(mkey)))
        except (ValueError, UnicodeDecodeError) as exc:
            raise BundleError(f"{archive}: {MANIFEST} is not valid JSON ({exc})", archive) from None
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise BundleError(f"{archive}: {MANIFEST} is not a geoloc-studio bundle manifest", archive)
        version = manifest.get("schema_version")
        if not isinstance(version, int) or not 1 <= version <= SCHEMA_VERSION:
            raise BundleError(f"{archive}: bundle schema_version {version!r} is not supported (this geoloc-studio "
                              f"reads 1..{SCHEMA_VERSION})", archive)
        listed = manifest.get("files")
        if not isinstance(listed, dict):
            raise BundleError(f"{archive}: {MANIFEST} has no 'files' table", archive)
        listed_names = {}
        for raw, info in listed.items():
            if not isinstance(info, dict) or not isinstance(info.get("sha256"), str) or not isinstance(info.get("bytes"), int):
                raise BundleError(f"{archive}: {MANIFEST}: entry {raw!r} lacks sha256/bytes", archive)
            listed_names[_safe_name(archive, raw)] = info
        extra = sorted(str(n) for n in files if n not in listed_names)
        if extra:
            raise BundleError(f"{archive}: member(s) not in the manifest: {', '.join(extra)}; refused", archive)
        absent = sorted(str(n) for n in listed_names if n not in files)
        if absent:
            raise BundleError(f"{archive}: listed in the manifest but missing: {', '.join(absent)}", archive)
        for name, m in files.items():
            info = listed_names[name]
            if m.size != info["bytes"]:
                raise BundleError(f"{archive}: member {name} holds {m.size} bytes, the manifest says {info['bytes']}: "
                                  f"tampered or damaged; refused", archive)
        tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".tmp", dir=folder.parent))
        try:
            total = 0
            for name, m in sorted(files.items()):
                data = read(m)
                if len(data) != listed_names[name]["bytes"] or _sha256(data) != listed_names[name]["sha256"]:
                    raise BundleError(f"{archive}: member {name} does not match its checksum in the manifest: "
                                      f"tampered or damaged; refused", archive)
                dest = tmp.joinpath(*name.parts)
                dest.parent.mkdir(parents=True, exist_ok=True)
                with open(dest, "xb") as f:
                    f.write(data)
                total += len(data)
            _check_project(tmp, archive)
            os.chmod(tmp, 0o777 & ~current_umask())
            if folder.exists():
                folder.rmdir()
            os.replace(tmp, folder)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return ImportResult(folder, len(files), total, manifest)


def _check_project(root: Path, archive: Path) -> None:
    """The unpacked project must load and its packs must verify, before it becomes the folder."""
    from geoloc_studio.errors import GeolocError
    from geoloc_studio.project import Project
    from geoloc_studio.qa.packs import open_verified

    try:
        Project.load(root)
    except GeolocError as exc:
        raise BundleError(f"{archive}: {str(exc).replace(str(root) + '/', '')}", archive) from None
    for manifest in sorted(root.glob("maps/*/manifest.json")):
        pack, error = open_verified(manifest.parent, root)
        if pack is None:
            raise BundleError(f"{archive}: {error}", archive)
