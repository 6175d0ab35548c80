"""`geoloc-studio export PROJECT --format FORMAT -o PATH`: the mode layer and its evidence for GIS
and HD-map tools; formats come from the `geoloc_studio.exporters` entry points."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="export the mode layer, map packs and evidence (gpkg, lanelet2, autoware, ...)",
                       description="Write the project's localisation-mode layer and the evidence behind it. "
                                   "Built-in formats: gpkg, geojson, kml, csv, lanelet2, autoware (a folder), "
                                   "bundle (zip); plugins add more (--list-formats).")
    p.add_argument("project", nargs="?", metavar="PROJECT", help="project folder or project.toml")
    p.add_argument("--format", "-f", metavar="FORMAT", help="export format (see --list-formats)")
    p.add_argument("-o", "--output", metavar="PATH",
                   help="output file (folder for autoware); '-' writes a text format to stdout")
    p.add_argument("--list-formats", action="store_true", help="list the installed formats and exit")
    p.add_argument("--allow-incomplete", action="store_true",
                   help="export even when a visual segment has no valid map pack or (bundle) there is no QA "
                        "report; what is missing is recorded in the output")
    p.add_argument("--projector", choices=["LocalCartesianUTM", "TransverseMercator", "Local"], default=None,
                   help="Autoware map frame for lanelet2/autoware (default LocalCartesianUTM; see docs/export.md)")
    p.add_argument("--area-half-width-m", type=float, default=None, metavar="M",
                   help="lanelet2/autoware: pose-estimator areas reach this far either side of the route (default 10)")
    p.add_argument("--id-start", type=int, default=None, metavar="N",
                   help="lanelet2/autoware: first OSM id (to merge into an existing vector map; default 1)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="a setting for a plugin format (repeatable)")
    p.set_defaults(func=run)


def run(args) -> int:
    from geoloc_studio.errors import UsageError
    from geoloc_studio.export import UnknownFormat, export_project, exporters, get_exporter
    from geoloc_studio.project import Project

    if args.list_formats:
        found, broken = exporters()
        for name, e in sorted(found.items()):
            where = "folder" if e.kind == "folder" else ("binary file" if e.binary else "text file, -o - ok")
            print(f"{name:10} {e.description} [{where}]")
        for name, why in sorted(broken.items()):
            print(f"{name:10} BROKEN plugin, skipped: {why}")
        return 0
    missing = [flag for flag, value in (("PROJECT", args.project), ("--format", args.format), ("-o", args.output))
               if not value]
    if missing:
        raise UsageError(f"{', '.join(missing)} required (see --help; --list-formats for the formats)")
    if args.area_half_width_m is not None and not 0 < args.area_half_width_m <= 100:
        raise UsageError("--area-half-width-m must be > 0 and <= 100")
    options: dict = {"allow_incomplete": args.allow_incomplete, "projector": args.projector,
                     "area_half_width_m": args.area_half_width_m, "id_start": args.id_start}
    for item in args.option:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--option {item!r}: expected KEY=VALUE")
        options.setdefault(key, value)
    try:
        exporter = get_exporter(args.format)
    except UnknownFormat as exc:
        raise UsageError(str(exc)) from None
    if args.output == "-" and not exporter.streamable:
        raise UsageError(f"{exporter.name} is {'a folder' if exporter.kind == 'folder' else 'binary'}; "
                         f"it cannot go to stdout: give a path with -o")
    project = Project.load(args.project)
    result = export_project(project, args.format, args.output, options)
    to = sys.stderr if result.dest == "-" else sys.stdout
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    for line in result.lines:
        print(line, file=to)
    if result.dest != "-":
        print(f"wrote {result.dest}", file=to)
    return 0
