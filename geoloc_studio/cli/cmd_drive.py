"""`geoloc-studio drive info|add|coverage|generate-sample`: inspect recorded drives, what they cover, and
render the sample drives."""

from __future__ import annotations

import argparse
import json

from geoloc_studio.cli import argtypes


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
    c.add_argument("--margin-m", type=argtypes.float_range(0, 10000), help="margin on both ends (default: forecast.margin_m)")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=run_coverage)

    g = dsub.add_parser("generate-sample", help="render the sample drives of a sample project (mapping, qa, Foxglove clip)",
                        description="Renders camera frames over every visual segment (+ margin) and GNSS/IMU over the "
                                    "whole route, writes PROJECT/drives/*.mcap and registers them. Deterministic; "
                                    "takes a while (~0.8 s a frame on 2 cores).")
    g.add_argument("project", nargs="?", default="sample_projects/urban_canyon", help="default: sample_projects/urban_canyon")
    g.add_argument("--only", nargs="+", choices=("mapping", "qa", "clip_foxglove"), help="drives to (re)generate")
    g.add_argument("--frame-margin-m", type=argtypes.float_range(0, 10000), default=60.0, help="frames this far beyond each visual segment (default 60)")
    g.add_argument("--workers", type=argtypes.positive_int, default=2, help="render processes (default 2)")
    g.add_argument("--quick", action="store_true", help="only the first tenth of each frame window")
    g.set_defaults(func=run_generate_sample)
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


def run_generate_sample(args) -> int:
    import sys
    import time
    from pathlib import Path

    from geoloc_studio.cli.main import UsageError
    from geoloc_studio.samples.drives import format_summary, generate

    if args.workers < 1:
        raise UsageError("--workers must be >= 1")

    def progress(frac: float, msg: str) -> None:
        print(f"[{frac * 100:5.1f}%] {msg}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    for s in generate(Path(args.project), args.quick, args.frame_margin_m, progress, args.only, args.workers):
        print(format_summary(s))
    print(f"generated in {time.perf_counter() - t0:.0f} s")
    return 0


def run_info(args) -> int:
    from geoloc_studio.drives.info import drive_info, format_info

    info = drive_info(args.file, _topics(args.topic) or None)
    print(json.dumps(info.to_dict(), indent=2) if args.json else format_info(info))
    return 1 if info.warnings and any("no summary" not in w for w in info.warnings) else 0


def run_add(args) -> int:
    from geoloc_studio.drives.coverage import format_coverage, project_coverage
    from geoloc_studio.drives.info import format_info
    from geoloc_studio.drives.project_drives import add_drive
    from geoloc_studio.project import Project

    project = Project.load(args.project)
    entry, info = add_drive(project, args.file, args.name, _topics(args.topic) or None)
    print(format_info(info))
    project.save()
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
