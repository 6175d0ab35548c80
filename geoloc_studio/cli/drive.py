"""`geoloc-studio drive info|add|coverage`: inspect recorded drives and what they cover.

Plugins add further `drive` sub-commands through ``geoloc_studio.commands`` entries named
``drive.<sub-command>`` (geoloc-samples adds `generate-sample`)."""

from __future__ import annotations

import argparse
import json

from geoloc_studio.cli import argtypes
from geoloc_studio.plugins import load_commands


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("drive", help="inspect MCAP drives, add them to a project, show segment coverage")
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
    c.add_argument("--margin-m", type=argtypes.float_range(0, 10000), help="margin on both ends (default: forecast.margin_m)")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=run_coverage)

    # Sub-commands that plugins add (e.g. `generate-sample` from geoloc-samples).
    for module in load_commands("drive").values():
        module.register(dsub)
    p.set_defaults(func=lambda args: _usage(p))


def _usage(p) -> int:
    p.print_help()
    return 2


def _topics(items: list[str]) -> dict[str, str]:
    from geoloc_studio.errors import UsageError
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
    from geoloc_studio.drives.coverage import format_coverage, project_coverage
    from geoloc_studio.drives.info import format_info
    from geoloc_studio.drives.project_drives import add_drive
    from geoloc_studio.forecast.start_screen import keep_start_screen
    from geoloc_studio.project import Project

    project = Project.load(args.project)
    entry, info = add_drive(project, args.file, args.name, _topics(args.topic) or None)
    print(format_info(info))
    project.save()
    keep_start_screen(project)  # the app's next start of the project stays a warm one
    print(f"added drive {entry.name!r} ({entry.path}) to {project.file}")
    rows = [r for r in project_coverage(project) if r.drive == entry.name]
    print(format_coverage(rows))
    return 0


def run_coverage(args) -> int:
    from geoloc_studio.drives.coverage import coverage_dicts, format_coverage, project_coverage
    from geoloc_studio.project import Project

    rows = project_coverage(Project.load(args.project), args.margin_m)
    print(json.dumps(coverage_dicts(rows), indent=2) if args.json else format_coverage(rows))
    return 0
