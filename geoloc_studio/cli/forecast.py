"""`geoloc-studio forecast PROJECT`: the GNSS forecast, its denied segments and the map storage they need."""

from __future__ import annotations

import argparse
import contextlib

from geoloc_studio.cli.options import add_max_hours_option, note_printer


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("forecast", help="forecast GNSS along the route, update the auto segments, print a summary")
    p.add_argument("project", help="project folder or project.toml")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--samples-csv", metavar="FILE", help="write one row per sample and epoch ('-': stdout)")
    p.add_argument("--no-cache", action="store_true", help="recompute even if the cached result is current")
    add_max_hours_option(p)
    p.set_defaults(func=run)


def segment_rows(result, segments) -> list[dict]:
    """Segments with the forecast numbers of the samples inside them."""
    import numpy as np

    rows = []
    unknown = result.unknown & ~result.denied
    lengths = result.sample_length_m
    for s in segments:
        inside = (result.chainage_m >= s.start_m) & (result.chainage_m <= s.end_m)
        if not inside.any():
            inside = np.arange(result.n_samples) == result.sample_at((s.start_m + s.end_m) / 2)
        rows.append({"id": s.id, "start_m": round(s.start_m, 2), "end_m": round(s.end_m, 2), "mode": s.mode,
                     "source": s.source, "availability": round(float(result.availability[inside].min()), 4),
                     "min_usable": int(result.min_usable[inside].min()),
                     "unknown_samples": int(unknown[inside].sum()),
                     "unknown_length_m": round(float(lengths[inside & unknown].sum()), 2)})
    return rows


def write_samples_csv(result, path) -> None:
    """One row per sample and epoch: chainage_m,x,y,time_utc,usable,usable_<constellation>...,blocked,pdop,hdop,state
    (state: gnss, denied or unknown: the DSM does not reach far enough to rule out an obstruction)."""
    import io

    import numpy as np

    from geoloc_studio.budget import require_memory
    from geoloc_studio.fsutil import write_output

    names = ["gps", "galileo", "glonass", "beidou"]
    n, e = result.usable.shape
    require_memory(n * e * 13 * 60, f"{path}: {n * e:,} rows of samples x epochs",
                   "use a larger step_s or sample_spacing_m for the CSV")
    zeros = np.zeros((n, e), np.int16)
    cols = [np.repeat(result.chainage_m, e), np.repeat(result.x_m, e), np.repeat(result.y_m, e)]
    ints = [result.usable.ravel()] + [result.usable_by_constellation.get(c, zeros).ravel() for c in names]
    ints.append(result.blocked.ravel())
    stamps = np.tile(np.array([str(t) + "Z" for t in result.times_utc], dtype=object), n)
    table = np.empty((n * e, 13), dtype=object)
    table[:, 0] = np.char.mod("%.2f", cols[0])
    table[:, 1] = np.char.mod("%.2f", cols[1])
    table[:, 2] = np.char.mod("%.2f", cols[2])
    table[:, 3] = stamps
    for k, col in enumerate(ints):
        table[:, 4 + k] = col.astype(str)
    table[:, 10] = np.char.mod("%.3f", result.pdop.ravel().astype(np.float64))
    table[:, 11] = np.char.mod("%.3f", result.hdop.ravel().astype(np.float64))
    table[:, 12] = np.repeat(result.state(), e)
    out = io.StringIO()
    out.write("chainage_m,x,y,time_utc,usable,usable_gps,usable_galileo,usable_glonass,usable_beidou,blocked,pdop,hdop,"
              "state\n")
    out.write("\n".join(",".join(row) for row in table))
    out.write("\n")
    write_output(path, out.getvalue())


def run(args) -> int:
    import json
    import sys

    from geoloc_studio.errors import UsageError
    from geoloc_studio.forecast import run_forecast
    from geoloc_studio.forecast.segments import update_auto_segments
    from geoloc_studio.forecast.start_screen import keep_start_screen
    from geoloc_studio.forecast.summary import predict_storage, visual_length_m
    from geoloc_studio.fsutil import check_output
    from geoloc_studio.project import Project

    if args.samples_csv == "-" and args.json:
        raise UsageError("--samples-csv - and --json would both write to stdout: give the CSV a file name")
    if args.samples_csv:
        check_output(args.samples_csv)  # before minutes of computing, not after
    project = Project.load(args.project)
    show = sys.stderr.isatty() and not args.json
    last = [-1]

    def progress(fraction: float, message: str) -> None:
        step = int(fraction * 10)
        if show and step != last[0]:
            last[0] = step
            print(f"  {fraction * 100:3.0f}%  {message}", file=sys.stderr)

    result = run_forecast(project, progress=progress, use_cache=not args.no_cache, max_hours=args.max_hours,
                          note=note_printer)
    segments, disagreements = update_auto_segments(project.model.segments, result.segments)
    if [s.model_dump() for s in segments] != [s.model_dump() for s in project.model.segments]:
        project.model.segments = segments
        project.save()
    # Saved or not, the cache and its glance are new: the app's next start draws from them at once.
    keep_start_screen(project, result.route_length_m)
    denied_m = visual_length_m(segments)
    rows = segment_rows(result, segments)
    if args.samples_csv:
        write_samples_csv(result, args.samples_csv)
    predicted = predict_storage(denied_m, project.model.map_builds)
    if args.json:
        print(json.dumps({
            "route_length_m": round(result.route_length_m, 2), "samples": result.n_samples, "epochs": result.n_epochs,
            "denied_length_m": round(denied_m, 2), "segments": rows,
            "unknown_samples": int((result.unknown & ~result.denied).sum()),
            "unknown_length_m": round(result.unknown_length_m, 2),
            "predicted_storage_bytes": round(predicted.paper_bytes), "predicted_pack_bytes": round(predicted.pack_bytes),
            "disagreements": [d.message for d in disagreements],
            "warnings": result.warnings,
        }, indent=2))
        return 0
    if args.samples_csv == "-":  # stdout carries the CSV: the summary goes to stderr
        with contextlib.redirect_stdout(sys.stderr):
            _print_summary(project, result, rows, segments, disagreements, denied_m, predicted)
    else:
        _print_summary(project, result, rows, segments, disagreements, denied_m, predicted)
    if args.samples_csv and args.samples_csv != "-":
        print(f"wrote {args.samples_csv}: {result.n_samples * result.n_epochs} rows")
    return 0


def _print_summary(project, result, rows, segments, disagreements, denied_m, predicted) -> None:
    import sys

    from geoloc_studio.forecast.segments import PAPER_BYTES_PER_M, predicted_storage_bytes

    storage, compact = predicted.paper_bytes, predicted.pack_bytes
    pack_rate, pack_source = predicted.pack_bytes_per_m, predicted.pack_rate_source
    f = project.model.forecast
    print(f"forecast {project.model.name}: {result.route_length_m:.0f} m route, {result.n_samples} samples every "
          f"{f.sample_spacing_m:g} m, {result.n_epochs} epochs ({f.start_utc:%Y-%m-%d %H:%M}..{f.end_utc:%Y-%m-%d %H:%M} UTC, "
          f"{f.step_s} s), {result.sat_name.size} satellites, {'+'.join(f.constellations)}")
    print(f"fix = >= {f.min_satellites} usable above {f.elevation_cutoff_deg:g} deg and the mask, PDOP <= {f.max_pdop:g}; "
          f"denied when availability < {f.availability_threshold:g}")
    print(f"{'id':8} {'start_m':>8} {'end_m':>8} {'length':>7} {'mode':6} {'source':6} {'avail':>6} {'min_use':>7} {'unknown':>8}")
    for r, s in zip(rows, segments):
        print(f"{r['id']:8} {r['start_m']:8.1f} {r['end_m']:8.1f} {s.length_m:7.1f} {r['mode']:6} {r['source']:6} "
              f"{r['availability']:6.3f} {r['min_usable']:7d} {r['unknown_length_m']:7.0f}m")
    share = denied_m / result.route_length_m if result.route_length_m else 0.0
    print(f"denied (visual) length {denied_m:.0f} m of {result.route_length_m:.0f} m ({share:.0%}); "
          f"unknown (DSM too small to tell) {int((result.unknown & ~result.denied).sum())} samples, "
          f"{result.unknown_length_m:.0f} m")
    print(f"predicted map storage: {storage / 1e6:.0f} MB at paper 1's {PAPER_BYTES_PER_M * 100 / 1e6:.0f} MB/100 m "
          f"(as map packs: {compact / 1e6:.1f} MB at {pack_rate * 100 / 1e6:.2f} MB/100 m, {pack_source}); "
          f"whole route at paper rate {predicted_storage_bytes(result.route_length_m) / 1e6:.0f} MB")
    for d in disagreements:
        print(f"disagreement: {d.message}")
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
