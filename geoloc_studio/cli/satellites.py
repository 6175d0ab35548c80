"""`geoloc-studio satellites`: azimuth/elevation of satellites from element sets at one place."""

from __future__ import annotations

import argparse

from geoloc_studio.cli import argtypes
from geoloc_studio.cli.options import add_max_hours_option, iso_utc, note_printer
from geoloc_studio.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("satellites", help="azimuth/elevation of every satellite above the horizon at one place")
    p.add_argument("elements", nargs="+", metavar="TLE", help="TLE/3LE or OMM (JSON, CSV, XML) files")
    p.add_argument("--lat", type=argtypes.latitude_deg, required=True, help="WGS84 latitude, degrees")
    p.add_argument("--lon", type=argtypes.longitude_deg, required=True, help="WGS84 longitude, degrees")
    p.add_argument("--height-m", type=argtypes.float_range(-1000, 100000), default=0.0,
                   help="height above the WGS84 ellipsoid")
    p.add_argument("--start", type=iso_utc, required=True, help="ISO 8601; UTC when no offset is given")
    p.add_argument("--end", type=iso_utc, required=True)
    p.add_argument("--step-s", type=argtypes.int_range(1, 31 * 86400), default=300)
    p.add_argument("-o", "--output", required=True, metavar="OUT.csv",
                   help="rows time_utc,norad_id,name,constellation,azimuth_deg,elevation_deg ('-': stdout)")
    add_max_hours_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import io
    import sys

    import numpy as np

    from geoloc_studio.budget import SATELLITES_ROW, Work, require_memory, require_time
    from geoloc_studio.fsutil import check_output, describe_output, write_output
    from geoloc_studio.satellites import azel_deg, epoch_problems, load_elements, satellite_ecef_m, stale_warnings

    if not -90 <= args.lat <= 90 or not -180 <= args.lon <= 360:
        raise UsageError("--lat must be in [-90, 90] and --lon in [-180, 360]")
    if args.end < args.start or args.step_s <= 0:
        raise UsageError("--end must not be before --start, and --step-s must be > 0")
    check_output(args.output)  # a bad output path is refused before the work, not after
    # Count the epochs before making them: 2000-2100 at 1 s would be 3.2e9 of them (25 GB).
    n_epochs = int((args.end - args.start).total_seconds() // args.step_s) + 1
    if n_epochs > 100000:
        raise UsageError(f"--start..--end at --step-s {args.step_s} is {n_epochs:,} epochs (at most 100,000): "
                         "use a larger --step-s or a shorter window")
    start = np.datetime64(args.start.replace(tzinfo=None), "s")
    end = np.datetime64(args.end.replace(tzinfo=None), "s")
    times = np.arange(start, end + np.timedelta64(1, "s"), np.timedelta64(args.step_s, "s"))
    sats, _ = load_elements(args.elements, strict=True)
    far = epoch_problems(sats, args.start, args.end)
    if far:
        from geoloc_studio.errors import InputError

        raise InputError("\n".join(far))
    require_memory(times.size * len(sats) * 8 * 12, f"{len(sats)} satellites over {times.size} epochs",
                   "use a larger --step-s or fewer element sets")
    require_time(Work([(times.size * len(sats), SATELLITES_ROW)]), f"{len(sats)} satellites over {times.size:,} epochs",
                 "use a larger --step-s, a shorter window or fewer element sets", args.max_hours, note=note_printer)
    for w in stale_warnings(sats, args.start, args.end):
        print(f"warning: {w}", file=sys.stderr)
    az, el = azel_deg([args.lon], [args.lat], [args.height_m], satellite_ecef_m(sats, times))
    az, el = az[0], el[0]  # (s, e)
    out = io.StringIO()
    out.write("time_utc,norad_id,name,constellation,azimuth_deg,elevation_deg\n")
    stamps = [str(t) + "Z" for t in times]
    rows = 0
    for k in range(times.size):
        for i in np.flatnonzero(el[:, k] > 0):
            s = sats[i]
            name = s.name.replace('"', "'")
            out.write(f'{stamps[k]},{s.norad_id},"{name}",{s.constellation},{az[i, k]:.4f},{el[i, k]:.4f}\n')
            rows += 1
    write_output(args.output, out.getvalue())
    counts = {c: sum(s.constellation == c for s in sats) for c in dict.fromkeys(s.constellation for s in sats)}
    visible = (el > 0).sum(axis=0)
    report = sys.stderr if args.output == "-" else sys.stdout  # stdout carries the CSV then
    print(f"{len(sats)} satellites ({', '.join(f'{v} {k}' for k, v in counts.items())}), {times.size} epochs", file=report)
    print(f"above 0 deg: min {visible.min()}, mean {visible.mean():.1f}, max {visible.max()} per epoch", file=report)
    print(f"wrote {describe_output(args.output)}: {rows} rows", file=report)
    return 0
