"""`geoloc-studio check PROJECT`: validate a project's inputs for real."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("check", help="validate a project's inputs for real; exit 1 when problems are found")
    p.add_argument("project", help="project folder or project.toml")
    p.add_argument("--strict", action="store_true", help="treat warnings as problems")
    p.set_defaults(func=run)


_MARK = {"ok": "ok  ", "warning": "WARN", "error": "FAIL"}


def run(args) -> int:
    from geoloc_studio.mapping.geoid import geoid_findings
    from geoloc_studio.mapping.source import odometry_findings
    from geoloc_studio.project import Project
    from geoloc_studio.project.checks import check_project

    project = Project.load(args.project)
    findings = check_project(project) + geoid_findings(project) + odometry_findings(project)
    print(f"{project.file}")
    for f in findings:
        print(f"  {_MARK[f.level]} {f.topic:<9} {f.message}")
        if f.level != "ok" and f.fix:
            print(f"       {'':<9} fix: {f.fix}")
    errors = sum(f.level == "error" for f in findings)
    warnings = sum(f.level == "warning" for f in findings)
    print(f"{errors} problem(s), {warnings} warning(s)")
    return 1 if errors or (args.strict and warnings) else 0
