"""`geoloc-studio horizon`: horizon masks of points from DSM tiles."""

from __future__ import annotations

import argparse

from geoloc_studio.cli import argtypes
from geoloc_studio.cli.options import add_max_hours_option, note_printer
from geoloc_studio.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("horizon", help="horizon elevation per azimuth at points, from DSM tiles")
    p.add_argument("inputs", nargs="+", metavar="DSM [DSM ...] POINTS.csv",
                   help="DSM GeoTIFF tiles, then a CSV with id,x,y (DSM CRS) and optional z (absolute antenna height)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.csv",
                   help="rows id,azimuth_deg,horizon_deg,covered_m ('-': stdout)")
    p.add_argument("--azimuth-step-deg", type=argtypes.azimuth_step_deg, default=2.0)
    p.add_argument("--max-distance-m", type=argtypes.float_range(0, 20000, lo_open=True), default=500.0)
    p.add_argument("--antenna-height-m", type=argtypes.float_range(0, 20), default=1.5,
                   help="above the ground found in the DSM (when no z)")
    add_max_hours_option(p)
    p.set_defaults(func=run)


SHOWN_POINTS = 20  # one summary line each; the rest are in the CSV


def _read_points(path):
    import csv

    import numpy as np

    from geoloc_studio.errors import InputError, printable

    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.DictReader(f)
            cols = [c.strip().lower() for c in (reader.fieldnames or [])]
            missing = [c for c in ("id", "x", "y") if c not in cols]
            if missing:
                raise InputError(f"{path}: missing column(s) {missing}; need id,x,y[,z]", path)
            ids, xs, ys, zs = [], [], [], []
            for lineno, row in enumerate(reader, start=2):
                row = {k.strip().lower(): (v or "").strip() for k, v in row.items() if k}
                try:
                    x, y = float(row["x"]), float(row["y"])
                    z = float(row["z"]) if row.get("z") else np.nan
                except (TypeError, ValueError):
                    raise InputError(f"{path}:{lineno}: x, y and z must be numbers", path) from None
                if not (np.isfinite(x) and np.isfinite(y)) or np.isinf(z):
                    raise InputError(f"{path}:{lineno}: x, y (and z) must be finite numbers", path)
                ids.append(printable(row["id"] or "")[:64] or f"line{lineno}")
                xs.append(x)
                ys.append(y)
                zs.append(z)
    except FileNotFoundError:
        raise InputError(f"{path}: points file not found", path) from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{path}: cannot read the points CSV ({printable(exc)[:160]})", path) from None
    if not ids:
        raise InputError(f"{path}: no points", path)
    return ids, np.array(xs), np.array(ys), np.array(zs)


def run(args) -> int:
    import sys

    import numpy as np

    from geoloc_studio.budget import RAY_CELL, Work, ray_cells, require_memory, require_time
    from geoloc_studio.fsutil import check_output, describe_output, write_output
    from geoloc_studio.terrain import antenna_heights_m, horizon_masks, open_dsm, robust_ground_m, sky_view_factor
    from geoloc_studio.terrain.masks_csv import masks_csv_bytes

    if len(args.inputs) < 2:
        raise UsageError("give at least one DSM tile and then the POINTS.csv file")
    *dsm_paths, points_path = args.inputs
    check_output(args.output)  # a bad output path is refused before the work, not after
    ids, x, y, z = _read_points(points_path)
    n_az = round(360.0 / args.azimuth_step_deg)
    require_memory(len(ids) * n_az * (8 * 9 + 40), f"{points_path}: {len(ids)} points x {n_az} azimuths",
                   "use fewer points or a larger --azimuth-step-deg", points_path)
    pad = args.max_distance_m + 10.0
    with open_dsm(dsm_paths) as mosaic:
        cells = ray_cells(args.max_distance_m, mosaic.cell_m, mosaic.bounds)
        require_time(Work([(len(ids) * n_az * cells, RAY_CELL)]),
                     f"{points_path}: {len(ids):,} points x {n_az:,} azimuths x {cells:,.0f} cells of {mosaic.cell_m:g} m",
                     "use fewer points, a larger --azimuth-step-deg or a shorter --max-distance-m", args.max_hours,
                     points_path, note_printer)
        dsm = mosaic.read((x.min() - pad, y.min() - pad, x.max() + pad, y.max() + pad))
    antenna = antenna_heights_m(dsm, x, y, robust_ground_m(dsm, x, y), args.antenna_height_m)
    given = ~np.isnan(z)
    z0 = np.where(given, z, antenna.z_m)
    lifted = np.where(given, 0.0, antenna.lifted_m)
    with np.errstate(invalid="ignore"):
        covered = antenna.surface_m >= z0  # (the points given their own height too)
    masks = horizon_masks(dsm, x, y, z0, args.azimuth_step_deg, args.max_distance_m)
    write_output(args.output, masks_csv_bytes(ids, masks.azimuths_deg, masks.horizon_deg, masks.covered_m))
    short = (masks.covered_m < args.max_distance_m).any(axis=1)
    outside = np.isnan(z0)
    with np.errstate(all="ignore"):
        top = np.max(np.where(np.isnan(masks.horizon_deg), -np.inf, masks.horizon_deg), axis=1)
    top[outside | np.isneginf(top)] = np.nan
    svf = sky_view_factor(masks.horizon_deg)
    report = sys.stderr if args.output == "-" else sys.stdout  # stdout carries the CSV then
    lines = [f"wrote {describe_output(args.output)}: {len(ids)} points x {masks.azimuths_deg.size} azimuths "
             f"(step {args.azimuth_step_deg:g} deg, max {args.max_distance_m:g} m)"]
    lines += [f"  {pid}: antenna {z0[i]:.2f} m, max horizon {top[i]:.1f} deg, sky-view factor {svf[i]:.3f}"
              + (f", stands on the DSM cell under it ({lifted[i]:.1f} m above the ground found)" if lifted[i] > 0 else "")
              + (", under the DSM surface there (its sky shut all round)" if covered[i] else "")
              + (", rays leave the DSM early" if short[i] else "") for i, pid in enumerate(ids[:SHOWN_POINTS])]
    if len(ids) > SHOWN_POINTS:
        lines.append(f"  ... and {len(ids) - SHOWN_POINTS} more points (all in {describe_output(args.output)}); "
                     f"{int(short.sum())} of {len(ids)} have rays leaving the DSM early")
    print("\n".join(lines), file=report)
    if outside.any():
        print(f"{int(outside.sum())} point(s) have no DSM data under them: "
              + ", ".join(np.array(ids)[outside][:10]), file=sys.stderr)
        return 1
    return 0
