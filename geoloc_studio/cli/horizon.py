"""`geoloc-studio horizon`: horizon masks of points from DSM tiles."""

from __future__ import annotations

import argparse

from geoloc_studio.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("horizon", help="horizon elevation per azimuth at points, from DSM tiles")
    p.add_argument("inputs", nargs="+", metavar="DSM [DSM ...] POINTS.csv",
                   help="DSM GeoTIFF tiles, then a CSV with id,x,y (DSM CRS) and optional z (absolute antenna height)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.csv", help="rows id,azimuth_deg,horizon_deg,covered_m")
    p.add_argument("--azimuth-step-deg", type=float, default=2.0)
    p.add_argument("--max-distance-m", type=float, default=500.0)
    p.add_argument("--antenna-height-m", type=float, default=1.5, help="above the ground found in the DSM (when no z)")
    p.set_defaults(func=run)


def _read_points(path):
    import csv

    import numpy as np

    from geoloc_studio.errors import InputError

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
                except ValueError:
                    raise InputError(f"{path}:{lineno}: x, y and z must be numbers", path) from None
                ids.append(row["id"])
                xs.append(x)
                ys.append(y)
                zs.append(z)
    except FileNotFoundError:
        raise InputError(f"{path}: points file not found", path) from None
    if not ids:
        raise InputError(f"{path}: no points", path)
    return ids, np.array(xs), np.array(ys), np.array(zs)


def run(args) -> int:
    import io
    import sys

    import numpy as np

    from geoloc_studio.fsutil import atomic_write_text
    from geoloc_studio.terrain import horizon_masks, open_dsm, robust_ground_m

    if len(args.inputs) < 2:
        raise UsageError("give at least one DSM tile and then the POINTS.csv file")
    if not 0 < args.azimuth_step_deg <= 90 or args.max_distance_m <= 0:
        raise UsageError("--azimuth-step-deg must be in (0, 90] and --max-distance-m > 0")
    *dsm_paths, points_path = args.inputs
    ids, x, y, z = _read_points(points_path)
    pad = args.max_distance_m + 10.0
    with open_dsm(dsm_paths) as mosaic:
        dsm = mosaic.read((x.min() - pad, y.min() - pad, x.max() + pad, y.max() + pad))
    ground = robust_ground_m(dsm, x, y)
    z0 = np.where(np.isnan(z), ground + args.antenna_height_m, z)
    masks = horizon_masks(dsm, x, y, z0, args.azimuth_step_deg, args.max_distance_m)
    out = io.StringIO()
    out.write("id,azimuth_deg,horizon_deg,covered_m\n")
    for i, pid in enumerate(ids):
        for az, h, cov in zip(masks.azimuths_deg, masks.horizon_deg[i], masks.covered_m[i]):
            out.write(f"{pid},{az:g},{'' if np.isnan(h) else f'{h:.3f}'},{cov:.2f}\n")
    atomic_write_text(args.output, out.getvalue())
    short = (masks.covered_m < args.max_distance_m).any(axis=1)
    outside = np.isnan(z0)
    print(f"wrote {args.output}: {len(ids)} points x {masks.azimuths_deg.size} azimuths "
          f"(step {args.azimuth_step_deg:g} deg, max {args.max_distance_m:g} m)")
    for i, pid in enumerate(ids):
        print(f"  {pid}: antenna {z0[i]:.2f} m, max horizon {np.nanmax(masks.horizon_deg[i]) if not outside[i] else np.nan:.1f} deg, "
              f"sky-view factor {np.mean(np.cos(np.radians(np.clip(np.nan_to_num(masks.horizon_deg[i]), 0, 90))) ** 2):.3f}"
              + (", rays leave the DSM early" if short[i] else ""))
    if outside.any():
        print(f"{int(outside.sum())} point(s) have no DSM data under them: "
              + ", ".join(np.array(ids)[outside][:10]), file=sys.stderr)
        return 1
    return 0
