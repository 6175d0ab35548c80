"""The layers the vector formats share, as shapely geometries + attribute rows in the project CRS.

GeoPackage writes all four; GeoJSON and KML write the mode layer (and the coverage), CSV its rows.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from geoloc_studio.export.context import ExportContext

#: The mode layer's colours (the first paper's convention: green = RTK-GNSS, red = visual).
MODE_COLOURS = {"gnss": (26, 150, 65), "visual": (215, 25, 28)}
MODE_LABELS = {"gnss": "RTK-GNSS", "visual": "visual localisation"}
#: Radius around each keyframe counted as covered (the QA report's coverage distance).
COVERAGE_RADIUS_M = 5.0


def route_modes(ctx: ExportContext) -> tuple[list, list[dict]]:
    """One LineString per segment and per GNSS stretch between segments."""
    from shapely import LineString

    geoms, rows = [], []
    for st in ctx.stretches:
        geoms.append(LineString(ctx.route_piece(st.start_m, st.end_m)))
        rows.append(st.properties())
    return geoms, rows


def samples(ctx: ExportContext) -> tuple[list, list[dict]]:
    """One Point per forecast sample with its numbers over the forecast's epochs."""
    import shapely

    f = ctx.forecast
    stretch_at = np.searchsorted([s.end_m for s in ctx.stretches], f.chainage_m, side="left")
    stretch_at = np.minimum(stretch_at, len(ctx.stretches) - 1)
    pdop = np.where(np.isfinite(f.pdop), f.pdop, np.nan).astype(np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-nan rows: no epoch solvable at that sample
        pdop_median = np.nanmedian(pdop, axis=1)
        pdop_max = np.nanmax(pdop, axis=1)
    solvable = np.isfinite(f.pdop).mean(axis=1)
    geoms = list(shapely.points(f.x_m, f.y_m))
    rows = []
    for i in range(f.n_samples):
        st = ctx.stretches[int(stretch_at[i])]
        rows.append({
            "chainage_m": round(float(f.chainage_m[i]), 2),
            "stretch": st.id, "mode": st.mode,
            "availability": round(float(f.availability[i]), 4),
            "usable_min": int(f.min_usable[i]),
            "usable_mean": round(float(f.mean_usable[i]), 2),
            "pdop_median": _num(pdop_median[i], 2),
            "pdop_max": _num(pdop_max[i], 2),
            "pdop_solvable_share": round(float(solvable[i]), 4),
            "sky_view_factor": round(float(f.sky_view_factor[i]), 4),
            "unknown": bool(f.unknown[i]),
            "ground_m": round(float(f.ground_m[i]), 2),
        })
    return geoms, rows


def map_coverage(ctx: ExportContext) -> tuple[list, list[dict]]:
    """Per verified map pack: the union of discs of ``COVERAGE_RADIUS_M`` around its keyframes."""
    import shapely

    from geoloc_studio.mapping.mappack import MapPack

    geoms, rows = [], []
    for st in ctx.stretches:
        if st.pack is None or not st.pack.usable:
            continue
        kf = MapPack.open(ctx.root / st.pack.path, verify=False).keyframes()
        centres = kf["centres_m"][:, :2]
        if not len(centres):
            continue
        area = shapely.union_all(shapely.buffer(shapely.points(centres), COVERAGE_RADIUS_M, quad_segs=8))
        covered = _covered_share(ctx, centres, st.start_m, st.end_m)
        m = st.pack.manifest
        geoms.append(shapely.MultiPolygon([area]) if area.geom_type == "Polygon" else area)
        rows.append({
            "segment": st.id, "map_pack": st.pack.path, "keyframes": int(len(centres)),
            "radius_m": COVERAGE_RADIUS_M, "area_m2": round(float(area.area), 1),
            "covered_share": round(covered, 4),
            "points": int(m["counts"]["points"]), "bytes": int(m["bytes"]["total"]),
            "source_drive": str((m.get("source_drive") or {}).get("name", "")),
            "created_utc": str(m.get("created_utc", "")),
        })
    return geoms, rows


def _covered_share(ctx: ExportContext, centres_xy_m: np.ndarray, start_m: float, end_m: float) -> float:
    """Share of the segment's chainage (0.5 m steps) within the coverage radius of a keyframe."""
    from scipy.spatial import cKDTree

    from geoloc_studio.route.geometry import vertex_chainage_m

    line = ctx.route_piece(start_m, end_m)
    along = vertex_chainage_m(line)
    s = np.arange(0.0, along[-1] + 1e-9, 0.5)
    pts = np.column_stack([np.interp(s, along, line[:, 0]), np.interp(s, along, line[:, 1])])
    d, _ = cKDTree(centres_xy_m).query(pts)
    return float(np.mean(d <= COVERAGE_RADIUS_M)) if len(s) else 0.0


def drives(ctx: ExportContext) -> tuple[list, list[dict]]:
    """Per drive, one LineString per run of fixes with the same status (runs joined end to start)."""
    from shapely import LineString

    from geoloc_studio.drives.info import STATUS_NAMES

    geoms, rows = [], []
    for d in ctx.drives:
        if d.fix_status is None or d.fix_x_m is None:
            continue
        ok = np.isfinite(d.fix_x_m) & np.isfinite(d.fix_y_m)
        x, y, status = d.fix_x_m[ok], d.fix_y_m[ok], d.fix_status[ok]
        if len(x) < 2:
            continue
        edges = np.flatnonzero(np.diff(status)) + 1
        starts, ends = np.r_[0, edges], np.r_[edges, len(x)]
        for a, b in zip(starts, ends):
            stop = min(b + 1, len(x))  # share the next run's first fix: the track stays unbroken
            if stop - a < 2:
                continue
            geoms.append(LineString(np.column_stack([x[a:stop], y[a:stop]])))
            s = int(status[a])
            rows.append({"drive": d.name, "status": s, "status_name": STATUS_NAMES.get(s, str(s)),
                         "fixes": int(b - a), "share": round(float(b - a) / len(x), 4)})
    return geoms, rows


def _num(v: float, digits: int) -> float | None:
    return None if not math.isfinite(float(v)) else round(float(v), digits)
