"""`geoloc-studio forecast-network NETWORK`: every edge of a road network forecast like a route."""

from __future__ import annotations

import argparse

from geoloc_studio.cli.options import add_max_hours_option, note_printer


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("forecast-network", help="forecast GNSS on every edge of a road network (OSM .pbf, GPKG, ...) "
                                                "on a dask cluster")
    p.add_argument("network", help="road network: .osm.pbf / .osm extract, or GeoPackage, Shapefile, GeoJSON lines")
    p.add_argument("-o", "--output", required=True, metavar="OUT.gpkg", help="edges + visual segments (QGIS styled); "
                                                                            "OUT.json beside it")
    p.add_argument("--layer", help="layer of a multi-layer network file")
    p.add_argument("--highways", default="drivable",
                   help="OSM highway classes: 'drivable' (default), 'all', or a comma list (primary,residential)")
    p.add_argument("--tile-m", type=float, default=500.0, help="task size: edges whose midpoints share a tile")
    from geoloc_studio.scale.options import add_arguments

    add_max_hours_option(p)
    add_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from geoloc_studio.forecast.network import DRIVABLE, forecast_network
    from geoloc_studio.scale.options import progress_printer, resolve_inputs

    dsm, dtm, tle, crs, settings = resolve_inputs(args)
    highways = {"drivable": DRIVABLE, "all": None}.get(args.highways) or tuple(
        h.strip() for h in args.highways.split(",") if h.strip())
    print(f"forecasting {args.network} ({settings.start_utc:%Y-%m-%dT%H:%MZ} .. {settings.end_utc:%Y-%m-%dT%H:%MZ}, "
          f"every {settings.step_s} s, clock model {settings.clock_model})", file=sys.stderr)
    s = forecast_network(args.network, dsm, tle, args.output, settings, dtm_path=dtm, crs=crs, layer=args.layer,
                         highways=highways, tile_m=args.tile_m, workers=args.workers, scheduler=args.scheduler,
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
          f"{s.storage_compact_bytes / 1e6:.1f} MB at geoloc-studio's compact 0.5 MB/100 m")
    return 0
