"""Generate the bundled ``urban_canyon`` sample project: a synthetic London-like city.

Run ``python -m geoloc_samples.urban_canyon [--out sample_projects/urban_canyon]``.

The city is built as vectors first (district street grids at different angles, blocks cut into
flat-roofed lots, squares, parks, tree clumps, a route whose legs are carved out as streets), then
rasterised: the DSM is exactly ground + the ``buildings.geojson`` prisms + tree bumps, so the
drive renderer and the exact polygon horizon reference see the same geometry as the forecast.
Everything is drawn from one seeded generator, so a run is byte-for-byte reproducible.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import rasterio
import rasterio.features
from rasterio.transform import from_origin

from geoloc_samples.city import Building
from geoloc_studio.errors import InputError
from geoloc_studio.fsutil import atomic_write_bytes, atomic_write_text

SEED = 20220204
CRS = "EPSG:27700"
# Lower-left corner of the DSM in British National Grid: Holborn / the City of London.
ORIGIN_XY_M = (530500.0, 180000.0)
SIZE_M = 2200
CELL_M = 1.0
NODATA = -9999.0
TLE_FILES = ("gps-ops_2022-02-04.txt", "galileo_2022-02-04.txt", "glo-ops_2022-02-04.txt", "beidou_2022-02-04.txt")

_ROUTE_Y_AVENUE = 640.0  # local y of the east-west avenue's centreline
_AVENUE_HALF_M = 20.0


@dataclass(frozen=True)
class District:
    """A street grid: blocks ``block_u_m`` x ``block_v_m`` separated by ``street_m`` wide streets,
    in a frame rotated ``angle_deg`` counter-clockwise from grid east, street centrelines through
    ``origin``."""

    name: str
    origin: tuple[float, float]
    angle_deg: float
    block_u_m: float
    block_v_m: float
    street_m: float
    height_m: tuple[float, float]
    low_rise_share: float
    lot_width_m: tuple[float, float]
    tower_share: float = 0.0


@dataclass(frozen=True)
class Leg:
    """A straight piece of the route carved out as a street ``2 * half_width_m`` wide."""

    name: str
    kind: str  # avenue | street | square | canyon
    start: tuple[float, float]
    end: tuple[float, float]
    half_width_m: float

    @property
    def length_m(self) -> float:
        return math.dist(self.start, self.end)


@dataclass
class City:
    """The vector city, world coordinates. ``trees`` rows: x_m, y_m, height_m, radius_m."""

    buildings: list[Building]
    trees: np.ndarray
    legs: list[Leg]
    route_xy_m: np.ndarray
    open_spaces: dict[str, object]
    districts: list[District] = field(default_factory=list)


def ground_elevation_m(x_local_m: np.ndarray, y_local_m: np.ndarray) -> np.ndarray:
    """Bare ground: a gentle slope up to the north-east with a broad swell, ~10-18 m OD."""
    x = np.asarray(x_local_m, dtype=np.float64) / SIZE_M
    y = np.asarray(y_local_m, dtype=np.float64) / SIZE_M
    return 11.0 + 4.0 * x + 2.5 * y + 1.2 * np.sin(2 * np.pi * 1.3 * x) * np.cos(2 * np.pi * 1.1 * y)


def _unit(angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    a = math.radians(angle_deg)
    return np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])


def _frame_point(d: District, u: float, v: float) -> tuple[float, float]:
    eu, ev = _unit(d.angle_deg)
    p = np.asarray(d.origin) + u * eu + v * ev
    return (float(p[0]), float(p[1]))


def _layout() -> tuple[list[District], list[Leg], dict[str, object], dict[str, object]]:
    """Districts, route legs, open spaces and district regions, in local metres (0..SIZE_M)."""
    from shapely.geometry import Polygon, box

    y_av = _ROUTE_Y_AVENUE
    # West and east are low-rise (the open streets where RTK-GNSS holds); only the canyon
    # walls, set in _buildings, are tall enough to deny GNSS.
    a = District("west", (880.0, y_av), 0.0, 70.0, 50.0, 16.0, (6.0, 14.0), 0.5, (12.0, 30.0))
    q1 = (985.0, 1040.0)
    b = District("city", q1, 28.0, 55.0, 40.0, 12.0, (25.0, 55.0), 0.0, (14.0, 36.0), tower_share=0.15)
    c = District("south", (1150.0, 600.0), -12.0, 90.0, 60.0, 20.0, (6.0, 22.0), 0.3, (14.0, 34.0))
    q2 = _frame_point(b, 6 * (b.block_u_m + b.street_m), 0.0)
    q3 = _frame_point(b, 6 * (b.block_u_m + b.street_m), 4 * (b.block_v_m + b.street_m))
    r1 = (1330.0, 1480.0)
    d = District("east", r1, 8.0, 60.0, 45.0, 13.0, (8.0, 20.0), 0.4, (14.0, 32.0))
    r2 = _frame_point(d, 3 * (d.block_u_m + d.street_m), 0.0)
    _, ev_d = _unit(d.angle_deg)
    t = (r2[1] - y_av) / ev_d[1]
    r3 = (float(r2[0] - t * ev_d[0]), y_av)
    legs = [
        Leg("avenue-west", "avenue", (520.0, y_av), (880.0, y_av), _AVENUE_HALF_M),
        Leg("west-street", "street", (880.0, y_av), (880.0, q1[1]), a.street_m / 2),
        Leg("square-1", "square", (880.0, q1[1]), q1, 8.0),
        Leg("canyon-1", "canyon", q1, q2, b.street_m / 2),
        Leg("canyon-2", "canyon", q2, q3, b.street_m / 2),
        Leg("square-2", "square", q3, r1, 8.0),
        Leg("canyon-3", "canyon", r1, r2, d.street_m / 2),
        Leg("boulevard", "street", r2, r3, 20.0),
        Leg("avenue-east", "avenue", r3, (1250.0, y_av), _AVENUE_HALF_M),
    ]
    open_spaces = {
        "avenue": box(0, y_av - _AVENUE_HALF_M, SIZE_M, y_av + _AVENUE_HALF_M),
        "square-1": box(850, 1000, 1000, 1085),
        "square-2": box(1190, 1400, 1335, 1525),
        "park-south": box(1250, 420, 1520, y_av - _AVENUE_HALF_M),
        "park-northwest": box(300, 1200, 550, 1400),
        "plaza-west": box(560, 900, 660, 980),
        "park-east": box(1800, 1000, 1980, 1150),
    }
    whole = box(0, 0, SIZE_M, SIZE_M)
    north = box(0, y_av, SIZE_M, SIZE_M)
    # The city district ends one east-district block row south of canyon-3 (so both canyon walls
    # are blocks parallel to it) and at the boulevard: district boundaries are streets.
    far = 5000.0
    eu_d, _ = _unit(d.angle_deg)
    edge = np.asarray(r1) - (d.block_v_m + d.street_m) * ev_d
    p_w = edge - far * eu_d
    p_e = edge + far * eu_d
    south_of_c3 = Polygon([tuple(p_w), tuple(p_e), (p_e[0], -far), (p_w[0], -far)])
    dir_blvd = np.asarray(r3) - np.asarray(r2)
    dir_blvd /= np.linalg.norm(dir_blvd)
    p_n = np.asarray(r2) - far * dir_blvd
    p_s = np.asarray(r2) + far * dir_blvd
    west_of_blvd = Polygon([tuple(p_n), tuple(p_s), (-far, p_s[1]), (-far, p_n[1])])
    east_of_905 = box(905, 0, SIZE_M, SIZE_M)
    reg_b = north.intersection(east_of_905).intersection(south_of_c3).intersection(west_of_blvd)
    regions = {
        "west": north.intersection(box(0, 0, 905, SIZE_M)),
        "city": reg_b,
        "south": whole.difference(north),
        "east": north.intersection(east_of_905).difference(reg_b),
    }
    return [a, b, c, d], legs, open_spaces, regions


def _lots_for_district(d: District, region, blocked, rng: np.random.Generator):
    """Cut the district's blocks (inside ``region``, outside ``blocked``) into lot polygons."""
    from shapely.affinity import affine_transform
    from shapely.geometry import box

    eu, ev = _unit(d.angle_deg)
    # frame (u, v) -> world: x = ox + u*eu_x + v*ev_x ; y = oy + u*eu_y + v*ev_y
    to_world = [eu[0], ev[0], eu[1], ev[1], d.origin[0], d.origin[1]]
    corners = np.asarray(region.exterior.coords if region.geom_type == "Polygon" else region.envelope.exterior.coords)
    rel = corners - np.asarray(d.origin)
    us, vs = rel @ eu, rel @ ev
    pu, pv = d.block_u_m + d.street_m, d.block_v_m + d.street_m
    area = region.buffer(-d.street_m / 2).difference(blocked)
    lots = []
    for iu in range(math.floor(us.min() / pu) - 1, math.ceil(us.max() / pu) + 1):
        for iv in range(math.floor(vs.min() / pv) - 1, math.ceil(vs.max() / pv) + 1):
            u0, v0 = iu * pu + d.street_m / 2, iv * pv + d.street_m / 2
            u1, v1 = u0 + d.block_u_m, v0 + d.block_v_m
            block = affine_transform(box(u0, v0, u1, v1), to_world)
            if not block.intersects(area):
                continue
            if rng.random() < d.tower_share:
                lots.append((affine_transform(box(u0, v0, u1, v1), to_world), True))
                continue
            depth = v1 - v0
            rows = [(v0, v1)]
            if depth >= 36:
                vm = v0 + depth * rng.uniform(0.4, 0.6)
                rows = [(v0, vm), (vm, v1)]
            for ra, rb in rows:
                u = u0
                while u < u1 - 1e-6:
                    w = rng.uniform(*d.lot_width_m)
                    ub = min(u + w, u1)
                    if u1 - ub < d.lot_width_m[0] * 0.5:
                        ub = u1
                    lots.append((affine_transform(box(u, ra, ub, rb), to_world), False))
                    u = ub
    return area, lots


def _clean_parts(geom, min_area_m2: float = 60.0, min_width_m: float = 5.0):
    """Simple, reasonably compact polygons of ``geom`` (slivers and holes are dropped)."""
    from shapely.geometry import Polygon

    parts = getattr(geom, "geoms", [geom])
    out = []
    for p in parts:
        if p.geom_type != "Polygon" or p.is_empty or p.area < min_area_m2:
            continue
        p = Polygon(p.exterior.coords).simplify(0.0)
        mrr = p.minimum_rotated_rectangle
        xy = np.asarray(mrr.exterior.coords)
        sides = np.linalg.norm(np.diff(xy[:3], axis=0), axis=1)
        if sides.min() < min_width_m or p.area < 0.45 * mrr.area:
            continue
        out.append(p)
    return out


def build_city(seed: int = SEED) -> City:
    """The whole vector city, deterministic for a given ``seed``."""
    import shapely
    from shapely.affinity import translate
    from shapely.geometry import LineString
    from shapely.ops import unary_union

    rng = np.random.default_rng(seed)
    districts, legs, open_spaces, regions = _layout()
    corridor = unary_union([LineString([lg.start, lg.end]).buffer(lg.half_width_m, cap_style="square") for lg in legs])
    blocked = unary_union([corridor, *open_spaces.values()])
    canyon_lines = {lg.name: LineString([lg.start, lg.end]) for lg in legs if lg.kind == "canyon"}
    canyon_district = {"canyon-1": "city", "canyon-2": "city", "canyon-3": None}
    canyon_height = {"city": (50.0, 80.0), "east": (35.0, 62.0)}

    polys: list[tuple[object, District, bool]] = []
    for d in districts:
        area, lots = _lots_for_district(d, regions[d.name], blocked, rng)
        for lot, tower in lots:
            for p in _clean_parts(lot.intersection(area)):
                polys.append((p, d, tower))

    buildings: list[Building] = []
    for p, d, tower in polys:
        near = [name for name, ln in canyon_lines.items() if ln.distance(p) < 10.0]
        canyon = near[0] if near else None
        if canyon is not None and (canyon_district[canyon] in (None, d.name)) and d.name in canyon_height:
            lo, hi = canyon_height[d.name]
        elif tower:
            lo, hi = 55.0, 80.0
        elif rng.random() < d.low_rise_share:
            lo, hi = 6.0, 10.0
        else:
            lo, hi = d.height_m
        height = round(float(rng.uniform(lo, hi)) * 2) / 2
        c = p.representative_point()
        ground = round(float(ground_elevation_m(c.x, c.y)), 2)
        buildings.append(Building(p, ground, round(ground + height, 2), len(buildings), d.name, canyon))

    trees = _place_trees(rng, legs, open_spaces, buildings, corridor)
    x0, y0 = ORIGIN_XY_M

    def to_world(g):
        return shapely.transform(translate(g, x0, y0), lambda xy: np.round(xy, 2))

    for bld in buildings:
        bld.polygon = to_world(bld.polygon)
    world_legs = [
        Leg(lg.name, lg.kind, (lg.start[0] + x0, lg.start[1] + y0), (lg.end[0] + x0, lg.end[1] + y0), lg.half_width_m)
        for lg in legs
    ]
    route = np.array([world_legs[0].start] + [lg.end for lg in world_legs])
    trees[:, 0] += x0
    trees[:, 1] += y0
    return City(
        buildings=buildings,
        trees=np.round(trees, 2),
        legs=world_legs,
        route_xy_m=np.round(route, 2),
        open_spaces={k: to_world(v) for k, v in open_spaces.items()},
        districts=districts,
    )


def _place_trees(rng, legs, open_spaces, buildings, corridor) -> np.ndarray:
    """Tree rows on the avenue verges and clumps in parks and squares, clear of buildings and
    at least 5 m from the carved route corridor (the canopy never overhangs the driven lanes)."""
    from shapely import STRtree
    from shapely.geometry import LineString, Point

    tree_index = STRtree([b.polygon for b in buildings])
    cand = []
    for x in np.arange(10.0, SIZE_M - 10.0, 15.0):
        for side in (-1, 1):
            cand.append((x + rng.uniform(-2, 2), _ROUTE_Y_AVENUE + side * 16.0, rng.uniform(9, 15), rng.uniform(3.5, 4.5), True))
    for name in ("park-south", "park-northwest", "plaza-west", "park-east", "square-1", "square-2"):
        poly = open_spaces[name]
        minx, miny, maxx, maxy = poly.bounds
        n_clumps = max(1, int(poly.area / 6000))
        for _ in range(n_clumps):
            cx, cy = rng.uniform(minx + 10, maxx - 10), rng.uniform(miny + 10, maxy - 10)
            for _ in range(int(rng.integers(4, 10))):
                cand.append((cx + rng.normal(0, 9), cy + rng.normal(0, 9), rng.uniform(8, 20), rng.uniform(3, 6.5), False))
    keep = []
    for x, y, h, r, verge in cand:
        disc = Point(x, y).buffer(r)
        if any(tree_index.geometries[i].distance(Point(x, y)) < r + 1.0 for i in tree_index.query(disc.buffer(1.0))):
            continue
        # Verge trees stand beside the avenue's lanes; elsewhere keep clear of every carved street.
        clear = r + 5.0
        if verge:
            other = [lg for lg in legs if lg.kind != "avenue"]
            if any(LineString([lg.start, lg.end]).distance(Point(x, y)) < lg.half_width_m + clear for lg in other):
                continue
            if abs(y - _ROUTE_Y_AVENUE) - r < 5.0:
                continue
        elif corridor.distance(Point(x, y)) < clear:
            continue
        keep.append((x, y, h, r))
    return np.array(keep, dtype=np.float64).reshape(-1, 4)


@dataclass(frozen=True)
class Grid:
    """A raster window in world coordinates: ``width`` x ``height`` cells of ``cell_m``."""

    west_m: float
    south_m: float
    width: int
    height: int
    cell_m: float = CELL_M

    @property
    def transform(self):
        return from_origin(self.west_m, self.south_m + self.height * self.cell_m, self.cell_m, self.cell_m)

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        xs = self.west_m + (np.arange(self.width) + 0.5) * self.cell_m
        ys = self.south_m + self.height * self.cell_m - (np.arange(self.height) + 0.5) * self.cell_m
        return xs, ys


def full_grid() -> Grid:
    return Grid(ORIGIN_XY_M[0], ORIGIN_XY_M[1], int(SIZE_M / CELL_M), int(SIZE_M / CELL_M))


def tree_canopy_m(x_m: np.ndarray, y_m: np.ndarray, trees: np.ndarray) -> np.ndarray:
    """Tree heights above ground: each tree is h * (1 - (d/r)^2)^2 inside radius r (smooth, zero
    slope at its rim); overlapping trees combine by maximum."""
    x_m, y_m = np.broadcast_arrays(np.asarray(x_m, dtype=np.float64), np.asarray(y_m, dtype=np.float64))
    out = np.zeros(x_m.shape)
    for tx, ty, h, r in trees:
        d2 = ((x_m - tx) ** 2 + (y_m - ty) ** 2) / (r * r)
        out = np.maximum(out, np.where(d2 < 1.0, h * (1.0 - d2) ** 2, 0.0))
    return out


def rasterise(city: City, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """``(dsm, dtm)`` float32 arrays (row 0 = north) on ``grid``.

    A cell is a building cell when its centre lies inside the footprint (GDAL's rule); its value
    is the footprint's flat ``roof_m``. Other cells are ground plus tree canopy.
    """
    xs, ys = grid.cell_centres()
    gx, gy = np.meshgrid(xs - ORIGIN_XY_M[0], ys - ORIGIN_XY_M[1])
    dtm = ground_elevation_m(gx, gy)
    trees = np.zeros(dtm.shape)
    for tx, ty, h, r in city.trees:
        c0 = int(math.floor((tx - r - grid.west_m) / grid.cell_m))
        c1 = int(math.ceil((tx + r - grid.west_m) / grid.cell_m)) + 1
        top = grid.south_m + grid.height * grid.cell_m
        r0 = int(math.floor((top - (ty + r)) / grid.cell_m))
        r1 = int(math.ceil((top - (ty - r)) / grid.cell_m)) + 1
        c0, c1, r0, r1 = max(c0, 0), min(c1, grid.width), max(r0, 0), min(r1, grid.height)
        if c0 >= c1 or r0 >= r1:
            continue
        wx, wy = np.meshgrid(xs[c0:c1], ys[r0:r1])
        sub = tree_canopy_m(wx, wy, np.array([[tx, ty, h, r]]))
        trees[r0:r1, c0:c1] = np.maximum(trees[r0:r1, c0:c1], sub)
    roofs = rasterio.features.rasterize(
        ((b.polygon, b.roof_m) for b in city.buildings),
        out_shape=(grid.height, grid.width),
        transform=grid.transform,
        fill=np.nan,
        dtype="float32",
    )
    dtm32 = _quantise(dtm)
    ground_trees = _quantise(dtm + trees)
    dsm = np.where(np.isnan(roofs), ground_trees, roofs).astype(np.float32)
    return dsm, dtm32


def _quantise(z_m: np.ndarray) -> np.ndarray:
    # 1/64 m steps are exact in float32 and make long runs of equal values that DEFLATE packs.
    return (np.round(np.asarray(z_m) * 64.0) / 64.0).astype(np.float32)


def geotiff_bytes(array: np.ndarray, grid: Grid, crs: str = CRS, nodata: float = NODATA) -> bytes:
    """A tiled, DEFLATE-compressed float32 GeoTIFF of ``array`` on ``grid``."""
    from rasterio.io import MemoryFile

    profile = {
        "driver": "GTiff",
        "width": grid.width,
        "height": grid.height,
        "count": 1,
        "dtype": "float32",
        "crs": crs,
        "transform": grid.transform,
        "nodata": nodata,
        "tiled": True,
        "blockxsize": 256,
        "blockysize": 256,
        "compress": "deflate",
        "predictor": 3,
        "zlevel": 9,
    }
    with MemoryFile() as mem:
        with mem.open(**profile) as dst:
            dst.write(array.astype(np.float32), 1)
            dst.update_tags(AREA_OR_POINT="Area")
        return bytes(mem.read())


def _crs_member() -> dict:
    return {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::27700"}}


def buildings_geojson(city: City) -> str:
    feats = []
    for i, b in enumerate(city.buildings):
        ring = [[float(x), float(y)] for x, y in b.polygon.exterior.coords]
        feats.append(
            {
                "type": "Feature",
                "properties": {
                    "id": i,
                    "district": b.district,
                    "height_m": b.height_m,
                    "ground_m": b.ground_m,
                    "roof_m": b.roof_m,
                },
                "geometry": {"type": "Polygon", "coordinates": [ring]},
            }
        )
    doc = {"type": "FeatureCollection", "name": "buildings", "crs": _crs_member(), "features": feats}
    return json.dumps(doc, separators=(",", ":")) + "\n"


def route_geojson(city: City) -> str:
    coords = [[float(x), float(y)] for x, y in city.route_xy_m]
    doc = {
        "type": "FeatureCollection",
        "name": "route",
        "crs": _crs_member(),
        "features": [
            {
                "type": "Feature",
                "properties": {"name": "urban_canyon sample route", "legs": [lg.name for lg in city.legs]},
                "geometry": {"type": "LineString", "coordinates": coords},
            }
        ],
    }
    return json.dumps(doc, indent=1) + "\n"


def leg_chainages(city: City) -> list[tuple[Leg, float, float]]:
    out, s = [], 0.0
    for leg in city.legs:
        out.append((leg, s, s + leg.length_m))
        s += leg.length_m
    return out


def project_toml(city: City) -> str:
    import tomlkit

    doc = tomlkit.document()
    doc.add(tomlkit.comment("geoloc_studio project: synthetic London-like city with deep street canyons."))
    doc.add(tomlkit.comment("Generated by `python -m geoloc_samples.urban_canyon`; edit freely."))
    doc.add("schema_version", 1)
    doc.add("name", "urban_canyon")
    doc.add(
        "description",
        "Synthetic city on British National Grid (Holborn / City of London): 1 m DSM with 6-80 m "
        "buildings, narrow canyons, squares and parks; a ~3.2 km route through three deep canyons.",
    )
    doc.add("crs", CRS)
    inputs = tomlkit.table()
    inputs.add("dsm", ["dsm.tif"])
    inputs.add("dtm", "dtm.tif")
    inputs["dtm"].comment("bare ground on the DSM's grid: the antenna stands on this")
    inputs.add("elements", [f"tle/{f}" for f in TLE_FILES])
    inputs["elements"].comment("CelesTrak snapshot of 2022-02-04, see tle/SOURCES.md")
    route = tomlkit.table()
    route.add("path", "route.geojson")
    inputs.add("route", route)
    doc.add("inputs", inputs)
    fc = tomlkit.table()
    fc.add("sample_spacing_m", 5.0)
    fc.add("antenna_height_m", 1.5)
    fc.add("azimuth_step_deg", 2.0)
    fc.add("max_distance_m", 500.0)
    fc["max_distance_m"].comment("the DSM covers the route buffered by this distance")
    fc.add("elevation_cutoff_deg", 10.0)
    fc.add("start_utc", datetime(2022, 2, 4, 6, 0, tzinfo=UTC))
    fc["start_utc"].comment("inside the element sets' validity (epochs 2022-01-29..02-04)")
    fc.add("end_utc", datetime(2022, 2, 5, 6, 0, tzinfo=UTC))
    fc.add("step_s", 300)
    fc.add("constellations", ["gps", "galileo", "glonass", "beidou"])
    fc.add("min_satellites", 4)
    fc.add("max_pdop", 6.0)
    fc.add("availability_threshold", 0.95)
    fc.add("min_segment_length_m", 20.0)
    fc.add("merge_gap_m", 30.0)
    fc.add("margin_m", 20.0)
    doc.add("forecast", fc)
    mapping = tomlkit.table()
    mapping.add("geoid_height_m", 45.9)
    mapping["geoid_height_m"].comment("sample drives' NavSatFix altitude = ODN height + 45.9 m (London)")
    mapping.add("antenna_above_camera_m", -0.1)
    mapping["antenna_above_camera_m"].comment("the sample drives' antenna is 0.1 m below the camera centre")
    doc.add("mapping", mapping)
    return tomlkit.dumps(doc)


def readme(city: City, sizes: dict[str, int]) -> str:
    heights = np.array([b.height_m for b in city.buildings])
    rows = []
    for leg, s0, s1 in leg_chainages(city):
        rows.append(f"| {leg.name} | {leg.kind} | {s0:7.1f} | {s1:7.1f} | {2 * leg.half_width_m:.0f} |")
    files = "\n".join(f"| `{k}` | {v:,} |" for k, v in sizes.items())
    return f"""# urban_canyon — synthetic sample project

A synthetic London-like city on British National Grid (EPSG:27700), lower-left corner
({ORIGIN_XY_M[0]:.0f}, {ORIGIN_XY_M[1]:.0f}) (Holborn / City of London), {SIZE_M} x {SIZE_M} m at
{CELL_M:g} m cells, with a {sum(lg.length_m for lg in city.legs):.0f} m route. Made for testing the
GNSS forecast: it has open avenues, squares and parks, and three deep street canyons.

Generated by

    python -m geoloc_samples.urban_canyon --out sample_projects/urban_canyon

(seed {SEED}; the run is deterministic — regenerate rather than edit the rasters).

## Files

| file | bytes |
|---|---|
{files}

- `dsm.tif` — surface model, float32, nodata {NODATA:g}, DEFLATE + float predictor, 256 tiles.
  Values are multiples of 1/64 m. Exactly: ground (`dtm.tif`) + tree canopies, and inside every
  footprint of `buildings.geojson` (cell centre inside the polygon) the flat `roof_m`.
- `dtm.tif` — the bare ground on the same grid ({float(ground_elevation_m(0, 0)):.1f} m at the
  south-west corner, rising gently to the north-east).
- `buildings.geojson` — {len(city.buildings)} footprints (EPSG:27700 via the GeoJSON `crs` member),
  properties `height_m` (roof above ground, {heights.min():.1f}-{heights.max():.1f} m, median
  {np.median(heights):.1f} m), `ground_m`, `roof_m` (absolute), `district`. Trees are *not* in
  this file: {len(city.trees)} trees are smooth bumps h (1 - (d/r)^2)^2 in the DSM only.
- `route.geojson` — the route centreline, a LineString in EPSG:27700.
- `tle/` — real GPS, Galileo, GLONASS and BeiDou element sets of 2022-02-04 with their `SOURCES.md`.
- `project.toml` — the project file (time window 2022-02-04T06:00Z to 2022-02-05T06:00Z, 300 s).

## Route legs (chainage from the west end)

| leg | kind | start (m) | end (m) | street width (m) |
|---|---|---|---|---|
{chr(10).join(rows)}

Canyon legs run between buildings 35-80 m tall on both sides; the forecast should find the
GNSS-denied stretches there. Load footprints with `geoloc_samples.city.load_buildings`.
"""


def keep_user_entries(new_toml: str, old_path: Path) -> str:
    """``new_toml`` with the drives, segments and map builds of an existing project file kept, so
    regenerating a sample never drops what other tools or the surveyor added to it."""
    import tomlkit

    if not old_path.is_file():
        return new_toml
    old = tomlkit.parse(old_path.read_text(encoding="utf-8"))
    new = tomlkit.parse(new_toml)
    if "drives" in old.get("inputs", {}):
        new["inputs"]["drives"] = old["inputs"]["drives"]
    for key in ("segments", "map_builds"):
        if key in old:
            new[key] = old[key]
    return tomlkit.dumps(new)


def copy_element_sets(tle_dir: Path, dest: Path) -> None:
    """Copy `TLE_FILES` and ``SOURCES.md`` from ``tle_dir`` into ``dest`` (a no-op onto themselves)."""
    dest.mkdir(exist_ok=True)
    for name in (*TLE_FILES, "SOURCES.md"):
        src = tle_dir / name
        if not src.is_file():
            raise InputError(f"{src}: element set not found (--tle-dir must hold {', '.join(TLE_FILES)} and SOURCES.md)",
                             src)
        if not (dest / name).exists() or not (dest / name).samefile(src):
            shutil.copyfile(src, dest / name)


def generate(out_dir: str | Path, seed: int = SEED, grid: Grid | None = None,
             tle_dir: str | Path | None = None) -> City:
    """Write the sample project into ``out_dir``; ``grid`` (default: the full DSM) lets tests
    rasterise a small window of the same city. ``tle_dir`` holds `TLE_FILES` and their
    ``SOURCES.md``, copied into ``out_dir/tle`` (None: ``tle/`` is left as it is)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    city = build_city(seed)
    grid = grid or full_grid()
    dsm, dtm = rasterise(city, grid)
    atomic_write_bytes(out / "dsm.tif", geotiff_bytes(dsm, grid))
    atomic_write_bytes(out / "dtm.tif", geotiff_bytes(dtm, grid))
    atomic_write_text(out / "buildings.geojson", buildings_geojson(city))
    atomic_write_text(out / "route.geojson", route_geojson(city))
    atomic_write_text(out / "project.toml", keep_user_entries(project_toml(city), out / "project.toml"))
    if tle_dir is not None:
        copy_element_sets(Path(tle_dir), out / "tle")
    sizes = {p.relative_to(out).as_posix(): p.stat().st_size for p in sorted(out.rglob("*")) if p.is_file() and p.name != "README.md"}
    atomic_write_text(out / "README.md", readme(city, sizes))
    return city


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="sample_projects/urban_canyon", help="project folder to write")
    parser.add_argument("--tle-dir", help="folder with the 2022-02-04 element sets and their SOURCES.md "
                                          "(default: keep the project's tle/ folder)")
    parser.add_argument("--seed", type=int, default=SEED)
    args = parser.parse_args(argv)
    city = generate(args.out, seed=args.seed, tle_dir=args.tle_dir)
    length = sum(lg.length_m for lg in city.legs)
    print(f"wrote {args.out}: {len(city.buildings)} buildings, {len(city.trees)} trees, route {length:.1f} m")
    for leg, s0, s1 in leg_chainages(city):
        print(f"  {leg.name:12s} {leg.kind:7s} {s0:7.1f}-{s1:7.1f} m  width {2 * leg.half_width_m:.0f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
