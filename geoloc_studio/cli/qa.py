"""`geoloc-studio qa`: the QA report of a project (HTML, Markdown, JSON); exit 0 when every
visual segment is ready, 1 when one needs work, 2 for usage errors and for a project that cannot be
read (no report is made then: a CI reading 1 as "needs work" must not take a broken file for it)."""

from __future__ import annotations

import sys
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "qa", help="check every visual segment and the forecast against the drives; write the QA report",
        description="Per visual segment: map pack and checksums, coverage, point density, size against the papers, "
                    "relocalisation of a second drive (from the runs `geoloc-studio relocalise` saved); the forecast "
                    "against every drive's own GNSS; a verdict. Writes PROJECT/qa/report.html with report.md and "
                    "report.json beside it. Exit 0: every visual segment ready; 1: needs work; 2: usage error or a "
                    "project file that cannot be read.")
    p.add_argument("project", metavar="PROJECT")
    p.add_argument("--drive", metavar="NAME", help="the QA drive whose relocalisation is the evidence "
                                                   "(default: the newest usable run per segment)")
    p.add_argument("-o", "--output", metavar="REPORT.html",
                   help="the HTML report (default PROJECT/qa/report.html); .md and .json are written beside it")
    p.add_argument("--json", action="store_true", help="also print the report's JSON to stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    from geoloc_studio.errors import UsageError
    from geoloc_studio.project import Project, ProjectError
    from geoloc_studio.qa import build_report, write_report
    from geoloc_studio.qa.text import SUMMARY_HEADER, confusion_summary, summary_row

    root = Path(args.project)
    if not root.exists():
        raise UsageError(f"{root}: no such project folder")
    try:
        project = Project.load(root)
    except ProjectError as exc:
        raise UsageError(f"no report: {exc}") from None
    names = [d.name for d in project.model.inputs.drives]
    if args.drive is not None and args.drive not in names:
        raise UsageError(f"no drive {args.drive!r} in {project.file} (drives: {', '.join(names) or 'none'})")
    if args.output is not None and Path(args.output).suffix.lower() not in (".html", ".htm"):
        raise UsageError(f"-o {args.output}: the report is HTML; name it *.html (the .md and .json go beside it)")
    if args.output is not None and Path(args.output).is_dir():
        raise UsageError(f"-o {args.output}: is a folder; name the HTML file")
    report = build_report(project, args.drive)
    paths = write_report(report, args.output)
    if args.json:
        sys.stdout.write(report.to_json())
    else:
        rows = [SUMMARY_HEADER] + [summary_row(s) for s in report.segments]
        widths = [max(len(r[i]) for r in rows) for i in range(len(SUMMARY_HEADER))]
        for r in rows:
            print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
        for reason in report.reasons:
            print(f"project: {reason}")
        for s in report.segments:
            for reason in s.reasons:
                print(f"{s.id}: {reason}")
        for c in report.drives:
            if c.status == "compared":
                print(confusion_summary(c))
            else:
                print(f"forecast vs drive {c.drive}: {c.message}")
        if not report.forecast.get("available"):
            print(f"forecast vs drives: {report.forecast['message']}")
        for w in report.warnings:
            print(f"warning: {w}")
        print(f"verdict: {report.verdict}")
    shown = {k: project.relative(v) if str(v).startswith(str(project.root)) else str(v) for k, v in paths.items()}
    print(f"report: {shown['html']} (+ {Path(shown['md']).name}, {Path(shown['json']).name})", file=sys.stderr)
    return report.exit_code
