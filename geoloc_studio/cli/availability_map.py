"""`geoloc-studio availability-map`: a GNSS availability raster (COG) of every street cell in a box."""

from __future__ import annotations

import argparse

from geoloc_studio.cli.options import add_max_hours_option, note_printer


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("availability-map", help="availability raster of every street cell in a box, tiled on a dask "
                                                "cluster, written as a Cloud-Optimised GeoTIFF")
    p.add_argument("--bbox", metavar="XMIN,YMIN,XMAX,YMAX", help="the box, in --crs (default: the DSM's); default: "
                                                                 "the [region] of --project")
    p.add_argument("--spacing-m", type=float, help="cell size of the raster (default 10)")
    p.add_argument("--tile-cells", type=int, help="task size: tiles of N x N cells (default 32)")
    p.add_argument("--open-ground-m", type=float,
                   help="a cell is street when the DSM is within this of the ground (default 1)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.tif")
    from geoloc_studio.scale.options import add_arguments

    add_max_hours_option(p)
    add_arguments(p, region=True)
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from geoloc_studio.errors import UsageError
    from geoloc_studio.forecast.region import availability_map
    from geoloc_studio.scale.options import progress_printer, resolve_inputs

    region = {"bbox": None, "spacing_m": 10.0, "tile_cells": 32, "open_ground_m": 1.0}
    if args.bbox is None:
        if not args.project:
            raise UsageError("give --bbox XMIN,YMIN,XMAX,YMAX, or --project PROJECT with a [region] section")
        from geoloc_studio.project import Project
        from geoloc_studio.scale.project_runs import region_arguments

        region = region_arguments(Project.load(args.project))
    else:
        try:
            region["bbox"] = [float(v) for v in args.bbox.split(",")]
        except ValueError:
            raise UsageError(f"--bbox {args.bbox!r}: give four numbers XMIN,YMIN,XMAX,YMAX") from None
        if len(region["bbox"]) != 4:
            raise UsageError(f"--bbox {args.bbox!r}: give four numbers XMIN,YMIN,XMAX,YMAX")
    for name in ("spacing_m", "tile_cells", "open_ground_m"):
        if getattr(args, name) is not None:
            region[name] = getattr(args, name)
    if region["tile_cells"] < 1:
        raise UsageError("--tile-cells must be >= 1")
    bbox, spacing_m = region["bbox"], region["spacing_m"]
    dsm, dtm, tle, crs, settings = resolve_inputs(args)
    print(f"availability map of {','.join(f'{v:g}' for v in bbox)} at {spacing_m:g} m ({settings.start_utc:%Y-%m-%dT%H:%MZ} .. "
          f"{settings.end_utc:%Y-%m-%dT%H:%MZ}, every {settings.step_s} s, clock model {settings.clock_model})",
          file=sys.stderr)
    s = availability_map(dsm, tle, bbox, spacing_m, args.output, settings, dtm_path=dtm, crs=crs,
                         tile_cells=region["tile_cells"], open_ground_m=region["open_ground_m"], workers=args.workers,
                         scheduler=args.scheduler, progress=progress_printer("tiles"),
                         max_hours=args.max_hours, note=note_printer)
    print(f"wrote {args.output} (Cloud-Optimised GeoTIFF, {s.cols} x {s.rows} cells of {s.spacing_m:g} m, 4 bands): "
          f"{s.street_cells} street cells ({s.street_km2:.3f} km2), mean availability {s.mean_availability:.3f}, "
          f"{s.denied_cells} cells denied, {s.unknown_cells} unknown; {s.tiles} tiles on {s.workers} worker(s) in "
          f"{s.seconds:.1f} s" + (f" ({s.tiles_resumed} resumed)" if s.tiles_resumed else ""))
    return 0
