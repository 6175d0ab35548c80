"""`geoloc-studio new FOLDER --route ... --dsm ... --tle ...`: create a project folder."""

from __future__ import annotations

import argparse

from geoloc_studio.cli.options import iso_with_offset


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("new", help="create a project folder from a route, DSM tiles and element sets")
    p.add_argument("folder", help="project folder to create (project.toml is written inside)")
    p.add_argument("--route", required=True, help="route centreline: GeoJSON, GPX, KML, GeoPackage, Shapefile, CSV")
    p.add_argument("--route-layer", help="layer of the route file, when it has several")
    p.add_argument("--dsm", required=True, action="append", help="DSM GeoTIFF tile (repeat for several)")
    p.add_argument("--dtm", help="optional bare-ground DTM GeoTIFF")
    p.add_argument("--tle", required=True, action="append", help="TLE/3LE/OMM element-set file (repeat)")
    p.add_argument("--name", help="project name (default: the folder name)")
    p.add_argument("--crs", help="working CRS (default: the DSM's projected CRS, else the route's UTM zone)")
    p.add_argument("--start", type=iso_with_offset,
                   help="time window start, ISO 8601 with offset (default: from the element sets)")
    p.add_argument("--end", type=iso_with_offset, help="time window end, ISO 8601 with offset")
    p.add_argument("--antenna-height-m", type=float, default=None, metavar="M",
                   help="GNSS antenna height above the road (default 1.5): the sky-view forecast and the check of "
                        "drive heights against the DTM use it")
    p.set_defaults(func=run)


def run(args) -> int:
    from geoloc_studio.project.create import create_project

    project = create_project(
        args.folder, args.route, args.dsm, args.tle,
        route_layer=args.route_layer, dtm=args.dtm, name=args.name, crs=args.crs,
        start_utc=args.start, end_utc=args.end, antenna_height_m=args.antenna_height_m,
    )
    f = project.model.forecast
    print(f"created {project.file}")
    print(f"  crs      {project.model.crs}")
    print(f"  window   {f.start_utc:%Y-%m-%dT%H:%MZ} .. {f.end_utc:%Y-%m-%dT%H:%MZ} every {f.step_s} s")
    print(f"next: geoloc-studio check {args.folder}")
    return 0
