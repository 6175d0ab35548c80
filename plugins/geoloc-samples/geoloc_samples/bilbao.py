"""Generate the bundled ``bilbao`` sample project from real LiDAR rasters (PNOA-LiDAR, IGN Spain,
CC BY 4.0, via github.com/UMEP-dev/umep-rust).

Run ``python -m geoloc_samples.bilbao [--data /work/shared/data/dsm] [--out sample_projects/bilbao]``.

The source tiles cover the lower Nervion estuary of greater Bilbao (Erandio, Leioa/Lamiako,
Sestao, Barakaldo; 43.30-43.33 N, 3.01-2.97 W), not Bilbao's own old town. The absolute DSM is the
5 m terrain DEM resampled (bilinear) onto the 2.5 m grid of the building-height nDSM, plus the
nDSM. The route is traced through the street corridors the nDSM shows: hand-picked waypoints,
joined by least-cost paths over building-free cells that prefer the middle of the street, then
checked sample by sample against the building mask.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from dataclasses import dataclass
from datetime import UTC
from pathlib import Path

import numpy as np
import rasterio
from rasterio.enums import Resampling
from rasterio.warp import reproject

from geoloc_samples.urban_canyon import TLE_FILES, copy_element_sets, keep_user_entries
from geoloc_studio.errors import InputError
from geoloc_studio.fsutil import atomic_write_bytes, atomic_write_text

DEM_NAME = "bilbao_DEM_5m_EPSG25830.tif"
NDSM_NAME = "bilbao_nDSM_buildings_2.5m_EPSG25830.tif"
CRS = "EPSG:25830"
NODATA = -9999.0

# Hand-picked from a render of the nDSM (row, col on the 2.5 m grid); each is snapped to the
# street centre nearby. Order: through the dense quarter's narrow lanes, down to the river,
# along the wide riverside corridor, then the wide street past the Erandio blocks.
WAYPOINTS_RC: tuple[tuple[int, int], ...] = (
    (560, 875),  # south-east corner of the dense hill-top quarter (Leioa / Lamiako side)
    (541, 860),
    (508, 807),  # its long NW-SE lane, ~5-8 m between buildings
    (444, 737),  # out at the north-west corner; the search finds the way down the slope
    (760, 962),  # along the river bank below the riverside buildings
    (800, 962),
    (935, 980),  # the wide north-south street along the Erandio blocks
    (1095, 980),
)
MIN_CLEARANCE_M = 1.8
FINE = 2  # the corridor search runs on a grid 2x finer than the nDSM (1.25 m cells)
WATER_M = 0.5  # terrain at or below this is the estuary
MAX_GRADE = 0.3  # steeper (on 5 m-smoothed terrain) is an embankment or cliff, not a street


@dataclass
class Rasters:
    dsm: np.ndarray  # float32, absolute metres
    dtm: np.ndarray  # float32, the DEM on the nDSM grid
    ndsm: np.ndarray  # int16 building heights above ground, 0 = no building
    transform: object
    crs: object


def compose(data_dir: str | Path) -> Rasters:
    """Absolute DSM = DEM (bilinear onto the nDSM grid) + nDSM."""
    data_dir = Path(data_dir)
    dem_path, ndsm_path = data_dir / DEM_NAME, data_dir / NDSM_NAME
    for p in (dem_path, ndsm_path):
        if not p.is_file():
            raise InputError(f"{p}: source raster not found (see {data_dir / 'SOURCES.md'})", p)
    with rasterio.open(ndsm_path) as src:
        ndsm = src.read(1)
        transform, crs, shape = src.transform, src.crs, (src.height, src.width)
    with rasterio.open(dem_path) as src:
        if src.crs != crs:
            raise InputError(f"{dem_path}: CRS {src.crs} differs from the nDSM's {crs}", dem_path)
        dem = src.read(1).astype(np.float32)
        dtm = np.empty(shape, dtype=np.float32)
        reproject(
            dem,
            dtm,
            src_transform=src.transform,
            src_crs=src.crs,
            dst_transform=transform,
            dst_crs=crs,
            resampling=Resampling.bilinear,
        )
    dsm = (dtm + ndsm.astype(np.float32)).astype(np.float32)
    return Rasters(dsm=dsm, dtm=dtm, ndsm=ndsm, transform=transform, crs=crs)


def clearance_m(building: np.ndarray, cell_m: float, factor: int = 2) -> np.ndarray:
    """Clearance on a grid ``factor`` times finer than ``building``: the distance from each fine
    cell centre to the nearest building cell's edge (0 on buildings). The finer grid lets a
    path run down the middle of a lane only two coarse cells wide."""
    from scipy.ndimage import distance_transform_edt

    fine = np.repeat(np.repeat(building, factor, axis=0), factor, axis=1)
    f_m = cell_m / factor
    d = distance_transform_edt(~fine) * f_m - f_m / 2
    return np.where(fine, 0.0, np.maximum(d, 0.0))


def snap(rc: tuple[int, int], clear: np.ndarray, radius: int = 4) -> tuple[int, int]:
    """The cell of largest clearance within ``radius`` cells of ``rc``: the street's middle."""
    r, c = rc
    r0, c0 = max(r - radius, 0), max(c - radius, 0)
    win = clear[r0 : r + radius + 1, c0 : c + radius + 1]
    i, j = np.unravel_index(int(np.argmax(win)), win.shape)
    return (r0 + int(i), c0 + int(j))


def least_cost_path(
    clear: np.ndarray,
    a: tuple[int, int],
    b: tuple[int, int],
    min_clear_m: float,
    allowed: np.ndarray | None = None,
    margin: int = 800,
) -> list[tuple[int, int]]:
    """8-connected cheapest cell path from ``a`` to ``b`` over cells with clearance >= ``min_clear_m``.

    Step cost = step length x (1 + 6 m / clearance): the path keeps to the middle of the street
    and takes a wider street when it is not much longer.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    r0 = max(min(a[0], b[0]) - margin, 0)
    r1 = min(max(a[0], b[0]) + margin + 1, clear.shape[0])
    c0 = max(min(a[1], b[1]) - margin, 0)
    c1 = min(max(a[1], b[1]) + margin + 1, clear.shape[1])
    win = clear[r0:r1, c0:c1]
    ok = win >= min_clear_m
    if allowed is not None:
        ok &= allowed[r0:r1, c0:c1]
    h, w = win.shape
    idx = np.arange(h * w).reshape(h, w)
    weight = 1.0 + 6.0 / np.maximum(win, 1e-3)
    rows, cols, vals = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        src = (slice(0, h - dr), slice(max(-dc, 0), w - max(dc, 0)))
        dst = (slice(dr, h), slice(max(dc, 0), w + min(dc, 0)))
        both = ok[src] & ok[dst]
        cost = math.hypot(dr, dc) * 0.5 * (weight[src] + weight[dst])
        rows.append(idx[src][both])
        cols.append(idx[dst][both])
        vals.append(cost[both])
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    graph = coo_matrix((vals, (rows, cols)), shape=(h * w, h * w)).tocsr()
    ia = idx[a[0] - r0, a[1] - c0]
    ib = idx[b[0] - r0, b[1] - c0]
    dist, pred = dijkstra(graph, directed=False, indices=ia, return_predecessors=True)
    if not np.isfinite(dist[ib]):
        raise InputError(f"no street corridor with {min_clear_m} m clearance joins cells {a} and {b}")
    path = [int(ib)]
    while path[-1] != ia:
        path.append(int(pred[path[-1]]))
    path.reverse()
    return [(r0 + p // w, c0 + p % w) for p in path]


def drivable_mask(r: Rasters, factor: int = FINE) -> np.ndarray:
    """Fine-grid cells where a street may run: not water, not steeper than ``MAX_GRADE``."""
    from scipy.ndimage import gaussian_filter

    cell_m = abs(r.transform.a)
    z = gaussian_filter(r.dtm.astype(np.float64), sigma=5.0 / cell_m)
    gy, gx = np.gradient(z, cell_m)
    ok = (np.hypot(gx, gy) <= MAX_GRADE) & (r.dtm > WATER_M)
    return np.repeat(np.repeat(ok, factor, axis=0), factor, axis=1)


def trace_route(r: Rasters, waypoints_rc=WAYPOINTS_RC, min_clear_m: float = MIN_CLEARANCE_M) -> np.ndarray:
    """Route vertices (n, 2) in the rasters' CRS through the street corridors between waypoints."""
    import shapely

    cell_m = abs(r.transform.a)
    obstacles = (r.ndsm > 0) | (r.dtm <= WATER_M)
    clear = clearance_m(obstacles, cell_m, FINE)
    allowed = drivable_mask(r)
    snapped = []
    for w in waypoints_rc:
        usable = np.where(allowed, clear, 0.0)
        p = snap((w[0] * FINE + FINE // 2, w[1] * FINE + FINE // 2), usable, 6)
        if usable[p] < min_clear_m:
            raise InputError(f"waypoint {w} is not within 7 m of a street cell with {min_clear_m} m clearance")
        snapped.append(p)
    cells: list[tuple[int, int]] = []
    for a, b in itertools.pairwise(snapped):
        leg = least_cost_path(clear, a, b, min_clear_m, allowed)
        cells += leg if not cells else leg[1:]
    rc = (np.asarray(cells, dtype=np.float64) + 0.5) / FINE  # fractional coarse row, col
    xs, ys = rasterio.transform.xy(r.transform, rc[:, 0] - 0.5, rc[:, 1] - 0.5, offset="center")
    line = shapely.LineString(np.column_stack([xs, ys]))
    # Drop the cell-staircase: the simplified line stays within 1 m of the corridor path.
    return np.round(np.asarray(line.simplify(1.0).coords), 2)


def building_clearance(r: Rasters, xy_m: np.ndarray) -> np.ndarray:
    """Exact distance (m) from each point to the nearest building cell (cells as squares)."""
    from scipy.spatial import cKDTree

    rows, cols = np.nonzero(r.ndsm > 0)
    bx, by = rasterio.transform.xy(r.transform, rows, cols, offset="center")
    centres = np.column_stack([bx, by])
    hx, hy = abs(r.transform.a) / 2, abs(r.transform.e) / 2
    tree = cKDTree(centres)
    _, idx = tree.query(xy_m, k=16)
    d = np.abs(centres[idx] - np.asarray(xy_m)[:, None, :])
    dist = np.hypot(np.maximum(d[..., 0] - hx, 0), np.maximum(d[..., 1] - hy, 0))
    return dist.min(axis=1)


def route_samples(xy_m: np.ndarray, spacing_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    import shapely

    line = shapely.LineString(xy_m)
    s = np.arange(0.0, line.length, spacing_m)
    pts = shapely.get_coordinates(shapely.line_interpolate_point(line, s))
    return s, pts


def _geotiff_bytes(array: np.ndarray, r: Rasters) -> bytes:
    from rasterio.io import MemoryFile

    profile = {
        "driver": "GTiff", "width": array.shape[1], "height": array.shape[0], "count": 1, "dtype": "float32",
        "crs": r.crs, "transform": r.transform, "nodata": NODATA, "tiled": True, "blockxsize": 256, "blockysize": 256,
        "compress": "deflate", "predictor": 3, "zlevel": 9,
    }
    with MemoryFile() as mem:
        with mem.open(**profile) as dst:
            dst.write(array.astype(np.float32), 1)
        return bytes(mem.read())


def _route_geojson(xy_m: np.ndarray) -> str:
    import json

    doc = {
        "type": "FeatureCollection",
        "name": "route",
        "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::25830"}},
        "features": [
            {
                "type": "Feature",
                "properties": {"name": "bilbao sample route: hill-top quarter lanes, river bank, Erandio street"},
                "geometry": {"type": "LineString", "coordinates": [[float(x), float(y)] for x, y in xy_m]},
            }
        ],
    }
    return json.dumps(doc, indent=1) + "\n"


def _project_toml() -> str:
    from datetime import datetime

    import tomlkit

    doc = tomlkit.document()
    doc.add(tomlkit.comment("geoloc_studio project on real LiDAR (PNOA-LiDAR, IGN Spain, CC BY 4.0; see SOURCES.md)."))
    doc.add(tomlkit.comment("Generated by `python -m geoloc_samples.bilbao`."))
    doc.add("schema_version", 1)
    doc.add("name", "bilbao")
    doc.add(
        "description",
        "Lower Nervion estuary, greater Bilbao (Leioa/Lamiako, Erandio): 2.5 m DSM = DEM + building nDSM; "
        "a route from a dense hill-top quarter's narrow lanes down to the river bank and along a wide street.",
    )
    doc.add("crs", CRS)
    inputs = tomlkit.table()
    inputs.add("dsm", ["dsm.tif"])
    inputs.add("dtm", "dtm.tif")
    inputs["dtm"].comment("the 5 m DEM resampled (bilinear) onto the DSM's 2.5 m grid")
    inputs.add("elements", [f"tle/{f}" for f in TLE_FILES])
    route = tomlkit.table()
    route.add("path", "route.geojson")
    inputs.add("route", route)
    doc.add("inputs", inputs)
    fc = tomlkit.table()
    for k, v in (("sample_spacing_m", 5.0), ("antenna_height_m", 1.5), ("azimuth_step_deg", 2.0),
                 ("max_distance_m", 500.0), ("elevation_cutoff_deg", 10.0)):
        fc.add(k, v)
    fc.add("start_utc", datetime(2022, 2, 4, 6, 0, tzinfo=UTC))
    fc["start_utc"].comment("inside the element sets' validity (epochs 2022-01-29..02-04)")
    fc.add("end_utc", datetime(2022, 2, 5, 6, 0, tzinfo=UTC))
    fc.add("step_s", 300)
    fc.add("constellations", ["gps", "galileo", "glonass", "beidou"])
    for k, v in (("min_satellites", 4), ("max_pdop", 6.0), ("availability_threshold", 0.95),
                 ("min_segment_length_m", 20.0), ("merge_gap_m", 30.0), ("margin_m", 20.0)):
        fc.add(k, v)
    doc.add("forecast", fc)
    return tomlkit.dumps(doc)


SOURCES_MD = """# Sources and licence

`dsm.tif` and `dtm.tif` are derived from two rasters of the UMEP SOLWEIG Rust port,
github.com/UMEP-dev/umep-rust, commit 9c2482e4edaea76f1b9f0595f396a768df7c0566 (2026-04-02):

| file | source path | CRS | res (m) | shape rows x cols | z range (m) | data licence / origin |
|---|---|---|---|---|---|---|
| bilbao_nDSM_buildings_2.5m_EPSG25830.tif | demos/data/bilbao/BDSM.tif | EPSG:25830 (UTM 30N) | 2.502 | 1359 x 1359 | 0 to 52 (relative building heights, int16) | PNOA-LiDAR, IGN Spain, CC BY 4.0 (demos/bilbao-demo.py) |
| bilbao_DEM_5m_EPSG25830.tif | demos/data/bilbao/DEM.tif | EPSG:25830 | 5.0 | 680 x 680 | -2 to 103 (terrain, int16) | PNOA-LiDAR, IGN Spain, CC BY 4.0 |

Attribution: **PNOA-LiDAR, (c) Instituto Geografico Nacional de Espana (IGN), CC BY 4.0**,
via github.com/UMEP-dev/umep-rust. Derived work: DEM resampled bilinearly to the nDSM grid
(`dtm.tif`), DSM = DEM + nDSM (`dsm.tif`), both float32; route traced on the nDSM.

The tiles cover the lower Nervion estuary of greater Bilbao (43.297-43.328 N, 3.007-2.965 W:
Leioa/Lamiako, Erandio, Sestao, Barakaldo), not Bilbao's city centre. The nDSM holds buildings
only: trees, bridges and other structures are absent from the DSM.

`tle/` holds real GNSS element sets; see `tle/SOURCES.md`.
"""  # noqa: E501 -- a Markdown table: its rows cannot wrap


def generate(out_dir: str | Path, data_dir: str | Path, tle_dir: str | Path | None = None) -> dict:
    """Write the sample project into ``out_dir`` from the two rasters in ``data_dir``; returns the
    route statistics. ``tle_dir``: element sets to copy into ``out_dir/tle`` (None: leave it)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    r = compose(data_dir)
    xy = trace_route(r)
    s, pts = route_samples(xy)
    clear = building_clearance(r, pts)
    atomic_write_bytes(out / "dsm.tif", _geotiff_bytes(r.dsm, r))
    atomic_write_bytes(out / "dtm.tif", _geotiff_bytes(r.dtm, r))
    atomic_write_text(out / "route.geojson", _route_geojson(xy))
    atomic_write_text(out / "project.toml", keep_user_entries(_project_toml(), out / "project.toml"))
    atomic_write_text(out / "SOURCES.md", SOURCES_MD)
    if tle_dir is not None:
        copy_element_sets(Path(tle_dir), out / "tle")
    stats = {
        "route_length_m": float(s[-1]),
        "vertices": int(len(xy)),
        "samples_1m": int(len(s)),
        "share_on_building_free_cells": float(np.mean(clear > 0)),
        "share_clearance_ge_2m": float(np.mean(clear >= 2.0)),
        "min_clearance_m": float(clear.min()),
        "median_clearance_m": float(np.median(clear)),
        "dsm_min_max_m": (float(r.dsm.min()), float(r.dsm.max())),
    }
    sizes = "\n".join(
        f"| `{q.relative_to(out).as_posix()}` | {q.stat().st_size:,} |"
        for q in sorted(out.rglob("*"))
        if q.is_file() and q.name != "README.md"
    )
    atomic_write_text(out / "README.md", _readme(stats, sizes))
    return stats


def _readme(stats: dict, sizes: str) -> str:
    return f"""# bilbao — sample project on real LiDAR

Lower Nervion estuary of greater Bilbao (Leioa/Lamiako hill-top quarter, the river bank, Erandio),
EPSG:25830, 1359 x 1359 cells of ~2.5 m (3.4 x 3.4 km). DSM = PNOA-LiDAR 5 m DEM resampled
bilinearly onto the 2.5 m building nDSM grid + the nDSM ({stats['dsm_min_max_m'][0]:.1f} to
{stats['dsm_min_max_m'][1]:.1f} m). Buildings only: no trees or bridges in the DSM. Attribution
and licence (CC BY 4.0): `SOURCES.md`.

Generated by

    python -m geoloc_samples.bilbao --data /work/shared/data/dsm --out sample_projects/bilbao

## Route

{stats['route_length_m']:.0f} m, {stats['vertices']} vertices (`route.geojson`, EPSG:25830). It starts in the dense
hill-top quarter, runs its long NW-SE lane (5-8 m between buildings), leaves it at the north-west
corner, winds down the slope to the river bank (the generator forbids cells steeper than
{MAX_GRADE:.0%} on 5 m-smoothed terrain and the estuary), follows the bank below the riverside
buildings and ends down the wide north-south street along the Erandio blocks. Waypoints were
picked by eye on an nDSM render and joined by least-cost paths over building-free cells that
keep to the middle of the street. Checked every 1 m against the nDSM: {stats['share_on_building_free_cells']:.1%}
of samples on building-free cells, {stats['share_clearance_ge_2m']:.2%} at least 2 m from a building cell,
minimum {stats['min_clearance_m']:.2f} m, median {stats['median_clearance_m']:.1f} m.

## Files

| file | bytes |
|---|---|
{sizes}
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help=f"folder with the two source rasters ({DEM_NAME}, {NDSM_NAME})")
    parser.add_argument("--out", default="sample_projects/bilbao", help="project folder to write")
    parser.add_argument("--tle-dir", help="folder with the 2022-02-04 element sets and their SOURCES.md "
                                          "(default: keep the project's tle/ folder)")
    args = parser.parse_args(argv)
    stats = generate(args.out, args.data, args.tle_dir)
    print(f"wrote {args.out}")
    for k, v in stats.items():
        print(f"  {k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
