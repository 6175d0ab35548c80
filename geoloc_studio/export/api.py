"""Export a project in one format: check what the format needs, then write it without ever
leaving a half-written output behind."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from geoloc_studio.errors import GeolocError, InputError
from geoloc_studio.export.context import ExportContext, MissingInput
from geoloc_studio.export.registry import Exporter, get_exporter
from geoloc_studio.fsutil import atomic_output, current_umask, replace_folder

#: Left in every folder export, so that a later export may replace the folder (and nothing else).
FOLDER_MARKER = ".geoloc-export.json"


class OutputRefused(GeolocError):
    """The output path is one the export must not write to."""


@dataclass
class ExportResult:
    exporter: Exporter
    dest: str
    lines: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def export_project(project, fmt: str, dest: str | os.PathLike, options: dict | None = None) -> ExportResult:
    """Write ``project`` as ``fmt`` to ``dest`` (``"-"``: stdout, text formats only)."""
    options = dict(options or {})
    exporter = get_exporter(fmt)
    ctx = ExportContext(project)
    dest_s = str(dest)
    if dest_s == "-" and not exporter.streamable:
        raise OutputRefused(f"{exporter.name} is {'a folder' if exporter.kind == 'folder' else 'binary'}; "
                            f"it cannot go to stdout: give a path with -o")
    preflight(ctx, exporter, bool(options.get("allow_incomplete")))
    if exporter.kind == "folder":
        lines = _write_folder(ctx, exporter, Path(dest), options)
    else:
        if dest_s != "-":
            _check_file_target(Path(dest))
        with atomic_output(dest, binary=exporter.binary) as out:
            lines = exporter.write(ctx, out, options)
    return ExportResult(exporter, dest_s, lines, ctx.warnings)


def preflight(ctx: ExportContext, exporter: Exporter, allow_incomplete: bool) -> None:
    """Raise :class:`MissingInput` listing everything ``exporter`` needs that is missing, each with
    the command to run; with ``allow_incomplete`` the gaps become warnings."""
    if "forecast" in exporter.needs:
        ctx.forecast  # noqa: B018 - raises MissingInput with the command to run
        ctx.stretches  # noqa: B018
    gaps = ctx.pack_problems() if "forecast" in exporter.needs else []
    if "packs" not in exporter.needs:
        ctx.warnings += [f"{g} (recorded in the export)" for g in gaps]
        gaps = []
    if ctx.qa_report is None and "qa" in exporter.needs:
        gaps.append(f"no QA report at {ctx.qa_report_path}: run `geoloc-studio qa {ctx.shown}`")
    elif ctx.qa_report is None and "forecast" in exporter.needs:
        ctx.warnings.append(f"no QA report ({ctx.qa_report_path.relative_to(ctx.root)}): the QA verdict fields are "
                            f"empty; run `geoloc-studio qa {ctx.shown}` first to fill them")
    if gaps and not allow_incomplete:
        raise MissingInput("\n".join(gaps) + "\nrun that first (or pass --allow-incomplete to export without "
                           + ("it)" if len(gaps) == 1 else "them)"))
    ctx.warnings += [f"{g} (left out: --allow-incomplete)" for g in gaps]


def _check_file_target(dest: Path) -> None:
    if dest.is_dir():
        raise OutputRefused(f"{dest}: is a folder; give a file name (e.g. {dest}/export.out)")


def _write_folder(ctx: ExportContext, exporter: Exporter, dest: Path, options: dict) -> list[str]:
    """Fill a fresh folder beside ``dest``, then swap it in: ``dest`` is the old export or the new."""
    dest = Path(os.path.abspath(dest))
    if dest.exists() or dest.is_symlink():
        if dest.is_symlink() or not dest.is_dir():
            raise OutputRefused(f"{dest}: exists and is not a folder; the {exporter.name} export is a folder")
        if any(dest.iterdir()) and not (dest / FOLDER_MARKER).is_file():
            raise OutputRefused(f"{dest}: exists, is not empty and was not written by `geoloc-studio export`; "
                                f"refusing to replace it (choose a new folder)")
    if not dest.parent.is_dir():
        raise InputError(f"{dest}: the folder {dest.parent} does not exist", dest)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
    try:
        lines = exporter.write(ctx, tmp, options)
        (tmp / FOLDER_MARKER).write_text(json.dumps({"format": exporter.name, "project": str(ctx.root)}) + "\n")
        os.chmod(tmp, 0o777 & ~current_umask())
        replace_folder(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return lines


__all__ = ["ExportResult", "MissingInput", "OutputRefused", "export_project", "preflight"]
