"""CSV: one row per segment and per GNSS stretch, with both ends in the project CRS and WGS84."""

from __future__ import annotations

import csv

import numpy as np

from geoloc_studio.export.registry import Exporter
from geoloc_studio.export.wgs84 import to_lonlat

COLUMNS = ["id", "kind", "mode", "source", "start_m", "end_m", "length_m", "availability", "min_usable",
           "map_pack", "map_pack_status", "qa_verdict", "qa_reasons", "note",
           "start_x_m", "start_y_m", "end_x_m", "end_y_m", "start_lon", "start_lat", "end_lon", "end_lat"]


def write(ctx, out, options: dict) -> list[str]:
    w = csv.DictWriter(out, COLUMNS, lineterminator="\n")
    w.writeheader()
    for st in ctx.stretches:
        piece = ctx.route_piece(st.start_m, st.end_m)
        ends = np.array([piece[0], piece[-1]])
        ll = to_lonlat(ctx.crs, ends)
        row = st.properties()
        row.update({"start_x_m": f"{ends[0, 0]:.3f}", "start_y_m": f"{ends[0, 1]:.3f}",
                    "end_x_m": f"{ends[1, 0]:.3f}", "end_y_m": f"{ends[1, 1]:.3f}",
                    "start_lon": f"{ll[0, 0]:.7f}", "start_lat": f"{ll[0, 1]:.7f}",
                    "end_lon": f"{ll[1, 0]:.7f}", "end_lat": f"{ll[1, 1]:.7f}"})
        w.writerow({k: ("" if row[k] is None else row[k]) for k in COLUMNS})
    return [f"CSV: {len(ctx.stretches)} rows (segments and GNSS stretches), coordinates in {ctx.crs} and WGS84"]


EXPORTER = Exporter(name="csv", description="CSV: one row per segment and GNSS stretch", write=write, suffix=".csv")
