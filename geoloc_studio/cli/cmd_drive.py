"""`geoloc-studio drive info|add|coverage`: inspect recorded drives and what they cover."""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("drive", help="inspect MCAP drives, add them to a project, show segment coverage")
    dsub = p.add_subparsers(dest="drive_command", metavar="SUBCOMMAND")

    i = dsub.add_parser("info", help="channels, counts, rates, time span, image size, GNSS fix status; exit 1 on problems")
    i.add_argument("file", help="MCAP file")
    i.add_argument("--json", action="store_true", help="print JSON instead of text")
    i.add_argument("--topic", action="append", default=[], metavar="ROLE=TOPIC",
                   help="use TOPIC for ROLE (image, camera_info, gnss, imu); repeatable")
    i.set_defaults(func=run_info)

    a = dsub.add_parser("add", help="record a drive in the project and show which segments it covers")
    a.add_argument("project", help="project folder or project.toml")
    a.add_argument("file", help="MCAP file")
    a.add_argument("--name", help="drive name (default: the file name without extension)")
    a.add_argument("--topic", action="append", default=[], metavar="ROLE=TOPIC", help="topic override; repeatable")
    a.set_defaults(func=run_add)

    c = dsub.add_parser("coverage", help="for every segment: which drives cover it (with margin) and with how many frames")
    c.add_argument("project", help="project folder or project.toml")
    c.add_argument("--margin-m", type=float, help="margin on both ends (default: forecast.margin_m)")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=run_coverage)
    p.set_defaults(func=lambda args: _usage(p))


def _usage(p) -> int:
    p.print_help()
    return 2


def _topics(items: list[str]) -> dict[str, str]:
    from geoloc_studio.cli.main import UsageError
    from geoloc_studio.project.model import DRIVE_TOPIC_ROLES

    out = {}
    for it in items:
        role, sep, topic = it.partition("=")
        if not sep or role not in DRIVE_TOPIC_ROLES or not topic:
            raise UsageError(f"--topic {it!r}: expected ROLE=TOPIC with ROLE one of {', '.join(DRIVE_TOPIC_ROLES)}")
        out[role] = topic
    return out


def run_info(args) -> int:
    from geoloc_studio.drives.info import drive_info, format_info

    info = drive_info(args.file, _topics(args.topic) or None)
    print(json.dumps(info.to_dict(), indent=2) if args.json else format_info(info))
    return 1 if info.warnings and any("no summary" not in w for w in info.warnings) else 0


def run_add(args) -> int:
    from pathlib import Path

    from geoloc_studio.drives.coverage import format_coverage, project_coverage
    from geoloc_studio.drives.info import drive_info, format_info
    from geoloc_studio.project import DriveInput, Project

    project = Project.load(args.project)
    path = Path(args.file).resolve()
    overrides = _topics(args.topic)
    info = drive_info(path, overrides or None)
    print(format_info(info))
    name = args.name or path.stem
    topics = {r: t for r, t in info.topics.items() if t} | overrides
    drives = [d for d in project.model.inputs.drives if d.name != name]
    drives.append(DriveInput(name=name, path=project.relative(path), topics=topics))
    project.model.inputs.drives = drives
    project.save()
    print(f"added drive {name!r} ({project.relative(path)}) to {project.file}")
    rows = [r for r in project_coverage(project) if r.drive == name]
    print(format_coverage(rows))
    return 0


def run_coverage(args) -> int:
    from geoloc_studio.drives.coverage import coverage_dicts, format_coverage, project_coverage
    from geoloc_studio.project import Project

    rows = project_coverage(Project.load(args.project), args.margin_m)
    print(json.dumps(coverage_dicts(rows), indent=2) if args.json else format_coverage(rows))
    return 0
