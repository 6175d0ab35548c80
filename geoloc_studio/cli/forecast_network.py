"""`geoloc-studio forecast-network NETWORK`: every edge of a road network forecast like a route."""

from __future__ import annotations

import argparse

from geoloc_studio.cli.options import add_max_hours_option, note_printer


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("forecast-network", help="forecast GNSS on every edge of a road network (OSM .pbf, GPKG, ...) "
                                                "on a dask cluster")
    p.add_argument("network", nargs="?", help="road network: .osm.pbf / .osm extract, or GeoPackage, Shapefile, "
                                              "GeoJSON lines (default: the [network] of --project)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.gpkg", help="edges + visual segments (QGIS styled); "
                                                                            "OUT.json beside it")
    p.add_argument("--layer", help="layer of a multi-layer network file")
    p.add_argument("--highways",
                   help="OSM highway classes: 'drivable' (default), 'all', or a comma list (primary,residential)")
    p.add_argument("--tile-m", type=float, help="task size: edges whose midpoints share a tile (default 500)")
    from geoloc_studio.scale.options import add_arguments

    add_max_hours_option(p)
    add_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from geoloc_studio.errors import UsageError
    from geoloc_studio.forecast.network import forecast_network, parse_highways
    from geoloc_studio.forecast.segments import COMPACT_PACK_BYTES_PER_M
    from geoloc_studio.scale.options import progress_printer, resolve_inputs

    net = {"network_path": args.network, "layer": None, "highways": parse_highways("drivable"), "tile_m": 500.0}
    if args.network is None:
        if not args.project:
            raise UsageError("give a NETWORK file, or --project PROJECT with a [network] section")
        from geoloc_studio.project import Project
        from geoloc_studio.scale.project_runs import network_arguments

        net = network_arguments(Project.load(args.project))
    network = net["network_path"]
    layer = args.layer or net["layer"]
    highways = parse_highways(args.highways) if args.highways else net["highways"]
    tile_m = args.tile_m if args.tile_m is not None else net["tile_m"]
    dsm, dtm, tle, crs, settings = resolve_inputs(args)
    print(f"forecasting {network} ({settings.start_utc:%Y-%m-%dT%H:%MZ} .. {settings.end_utc:%Y-%m-%dT%H:%MZ}, "
          f"every {settings.step_s} s, clock model {settings.clock_model})", file=sys.stderr)
    s = forecast_network(network, dsm, tle, args.output, settings, dtm_path=dtm, crs=crs, layer=layer,
                         highways=highways, tile_m=tile_m, workers=args.workers, scheduler=args.scheduler,
                         progress=progress_printer("tiles"),
                         max_hours=args.max_hours, note=note_printer)
    for note in s.notes:
        print(f"note: {note}", file=sys.stderr)
    print(f"wrote {args.output} and {args.output.removesuffix('.gpkg')}.json: {s.edges} edges, {s.length_m / 1000:.2f} km, "
          f"{s.samples} samples in {s.tasks} tiles on {s.workers} worker(s) in {s.seconds:.1f} s"
          + (f" ({s.tasks_resumed} tiles resumed)" if s.tasks_resumed else ""))
    share = s.visual_m / s.length_m if s.length_m else 0.0
    print(f"visual localisation needed on {s.visual_m / 1000:.2f} km ({100 * share:.1f} %), GNSS on "
          f"{(s.length_m - s.visual_m) / 1000:.2f} km; {s.unknown_samples} samples unknown (rays leave the DSM)")
    print(f"predicted map-pack storage: {s.storage_paper_bytes / 1e9:.2f} GB at the paper's 30 MB/100 m, "
          f"{s.storage_compact_bytes / 1e6:.1f} MB at geoloc-studio's compact "
          f"{COMPACT_PACK_BYTES_PER_M * 100 / 1e6:g} MB/100 m")
    return 0
