"""Route centrelines: read from any vector format and CRS, clean, resample by chainage."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pyproj import CRS, Geod, Transformer

from geoloc_studio.errors import InputError, printable
from geoloc_studio.route.geometry import vertex_chainage_m

WGS84 = CRS.from_epsg(4326)
_GEOD = Geod(ellps="WGS84")

# Consecutive vertices closer than this are one vertex (GPS logs repeat fixes when standing).
_MIN_VERTEX_SPACING_M = 1e-3

_CSV_COLUMNS = (
    (("x", "y"), None),
    (("easting", "northing"), None),
    (("lon", "lat"), WGS84),
    (("longitude", "latitude"), WGS84),
    (("lng", "lat"), WGS84),
)


@dataclass(frozen=True)
class RouteLine:
    """A cleaned route centreline in a projected CRS."""

    xy_m: np.ndarray  # (n, 2) float64
    crs: CRS
    source: Path
    # where a multi-part line's parts were joined: (chainage of the join, straight gap bridged), m
    joins_m: tuple[tuple[float, float], ...] = ()

    @property
    def length_m(self) -> float:
        return float(np.hypot(*np.diff(self.xy_m, axis=0).T).sum())


@dataclass(frozen=True)
class RouteSamples:
    """Route samples every ``spacing_m`` of chainage (the last one at the route's end).

    ``heading_deg`` is the direction of travel clockwise from *true* north.
    """

    chainage_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    lon_deg: np.ndarray
    lat_deg: np.ndarray
    heading_deg: np.ndarray
    crs: CRS
    spacing_m: float

    def __len__(self) -> int:
        return len(self.chainage_m)

    @property
    def length_m(self) -> float:
        return float(self.chainage_m[-1]) if len(self.chainage_m) else 0.0

    @property
    def xy_m(self) -> np.ndarray:
        return np.column_stack([self.x_m, self.y_m])


def read_route(path: str | Path, layer: str | None = None, crs: CRS | str | None = None) -> RouteLine:
    """Read a route centreline and return it in ``crs`` (default: the file's own CRS if projected,
    else the UTM zone of the route).

    GeoJSON, GPX (tracks, else routes), KML, GeoPackage, Shapefile and anything else GDAL reads;
    CSV with ``x,y`` (in ``crs``) or ``lon,lat`` columns; plus route-importer plugins by suffix.
    Multi-part lines are joined in order, each part turned to continue from the previous end.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: route file not found", path)
    if path.is_dir() and path.suffix.lower() not in (".gdb", ".shp"):
        raise InputError(f"{path}: is a folder, not a route file", path)
    from geoloc_studio.plugins import route_importer_for

    plugin = route_importer_for(path.suffix.lower())
    if plugin is not None:
        parts, src_crs = plugin(path, layer)
    elif path.suffix.lower() == ".csv":
        parts, src_crs = _read_csv(path, crs)
    else:
        parts, src_crs = _read_ogr(path, layer)
    xy, starts = _join(parts, path)
    bad = np.flatnonzero(~np.isfinite(xy).all(axis=1))
    if bad.size:
        raise InputError(f"{path}: vertex {bad[0] + 1} (of {len(xy)}) has a non-finite coordinate "
                         f"({xy[bad[0], 0]!r}, {xy[bad[0], 1]!r}); {bad.size} such vertex(es) in all", path)
    if src_crs.is_geographic:
        lon_max, lat_max = float(np.abs(xy[:, 0]).max()), float(np.abs(xy[:, 1]).max())
        if lon_max > 360 or lat_max > 90:
            implicit = path.suffix.lower() in (".geojson", ".json")
            head = (f"{path}: a GeoJSON without 'crs' is WGS84 lon/lat (RFC 7946), but these look like projected "
                    "coordinates" if implicit else f"{path}: the coordinates are read as {src_crs.name} lon/lat, but "
                    "they look like projected ones")
            raise InputError(f"{head} (|x| up to {lon_max:,.0f}, |y| up to {lat_max:,.0f}); reproject the file to "
                             "lon/lat or save it with its CRS", path)
    target = CRS.from_user_input(crs) if crs is not None else None
    if target is None:
        target = src_crs if src_crs.is_projected else utm_crs_for(xy, src_crs)
    if not target.is_projected:
        raise InputError(f"{path}: the working CRS {target.to_string()} is not projected; use a metric CRS", path)
    if src_crs != target:
        tr = Transformer.from_crs(src_crs, target, always_xy=True)
        x, y = tr.transform(xy[:, 0], xy[:, 1])
        xy = np.column_stack([x, y])
    if not np.isfinite(xy).all():
        raise InputError(f"{path}: some vertices fall outside {target.name} and cannot be projected", path)
    chainage = vertex_chainage_m(xy)
    joins = tuple((float(chainage[k - 1]), float(chainage[k] - chainage[k - 1])) for k in starts)
    xy = _drop_repeats(xy)
    if len(xy) < 2:
        raise InputError(f"{path}: the route has fewer than two distinct vertices", path)
    return RouteLine(xy_m=xy, crs=target, source=path, joins_m=joins)


def utm_crs_for(xy: np.ndarray, crs: CRS) -> CRS:
    """The WGS84 UTM zone CRS containing the centre of ``xy``."""
    lon, lat = Transformer.from_crs(crs, WGS84, always_xy=True).transform(*np.mean(xy, axis=0))
    zone = int((lon + 180) // 6) % 60 + 1
    return CRS.from_epsg((32600 if lat >= 0 else 32700) + zone)


def resample(line: RouteLine, spacing_m: float) -> RouteSamples:
    """Samples every ``spacing_m`` along ``line``, with the route's end as the last sample."""
    if not spacing_m > 0:
        raise ValueError("spacing_m must be > 0")
    seg = np.hypot(*np.diff(line.xy_m, axis=0).T)
    vertex_m = np.concatenate([[0.0], np.cumsum(seg)])
    length_m = vertex_m[-1]
    from geoloc_studio.budget import require_memory

    n = length_m / spacing_m + 2
    require_memory(n * 8 * 24, f"{line.source}: {length_m:,.0f} m of route every {spacing_m:g} m ({n:,.0f} samples)",
                   "use a larger sample spacing", line.source)
    chainage = np.arange(0.0, length_m, spacing_m)
    if length_m - chainage[-1] > 1e-9:
        chainage = np.append(chainage, length_m)
    x = np.interp(chainage, vertex_m, line.xy_m[:, 0])
    y = np.interp(chainage, vertex_m, line.xy_m[:, 1])
    # Heading from the edge each sample lies on (the last sample uses the last edge).
    edge = np.clip(np.searchsorted(vertex_m, chainage, side="right") - 1, 0, len(seg) - 1)
    d = np.diff(line.xy_m, axis=0)[edge] / seg[edge, None]
    to_wgs = Transformer.from_crs(line.crs, WGS84, always_xy=True)
    lon, lat = to_wgs.transform(x, y)
    # A 1 m step along the edge, measured on the ellipsoid, gives the true (not grid) heading.
    lon2, lat2 = to_wgs.transform(x + d[:, 0], y + d[:, 1])
    az, _, _ = _GEOD.inv(lon, lat, lon2, lat2)
    return RouteSamples(
        chainage_m=chainage,
        x_m=x,
        y_m=y,
        lon_deg=np.asarray(lon),
        lat_deg=np.asarray(lat),
        heading_deg=np.mod(np.asarray(az), 360.0),
        crs=line.crs,
        spacing_m=float(spacing_m),
    )


def load_project_route(project) -> RouteSamples:
    """The project's route, in its working CRS, resampled at its sample spacing."""
    route = project.model.inputs.route
    line = read_route(project.resolve(route.path), route.layer, project.model.crs)
    return resample(line, project.model.forecast.sample_spacing_m)


# ---------------------------------------------------------------- readers
def _read_csv(path: Path, crs: CRS | str | None) -> tuple[list[np.ndarray], CRS]:
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            reader = csv.DictReader(f)
            header = {h.strip().lower(): h for h in (reader.fieldnames or [])}
            rows = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{path}: cannot read CSV: {printable(exc)[:200]}", path) from None
    for (cx, cy), col_crs in _CSV_COLUMNS:  # noqa: B007 -- the matching pair and its CRS are used below
        if cx in header and cy in header:
            break
    else:
        names = [h for h in header if h.replace("_", "").isalnum() and len(h) <= 24]
        # Name the columns only when they look like column names: never echo a foreign file's line.
        found = names if names and len(names) == len(header) and len(names) <= 12 else "no usable header line"
        raise InputError(f"{path}: CSV needs 'x,y' (in the working CRS) or 'lon,lat' columns; found {found}", path)
    if col_crs is None:
        if crs is None:
            raise InputError(f"{path}: CSV 'x,y' columns need the working CRS to be known (give crs=...)", path)
        col_crs = CRS.from_user_input(crs)
    xy = np.empty((len(rows), 2))
    for i, row in enumerate(rows):
        try:
            xy[i] = float(row[header[cx]]), float(row[header[cy]])
        except (TypeError, ValueError):
            shown = f"{printable(row.get(header[cx]))[:30]!r}, {printable(row.get(header[cy]))[:30]!r}"
            raise InputError(f"{path}:{i + 2}: {shown} is not a pair of numbers", path) from None
        if not np.isfinite(xy[i]).all():
            raise InputError(f"{path}:{i + 2}: {cx},{cy} = {xy[i, 0]!r}, {xy[i, 1]!r} is not a finite position", path)
        if col_crs is not None and col_crs.is_geographic and not (-180 <= xy[i, 0] <= 360 and -90 <= xy[i, 1] <= 90):
            raise InputError(f"{path}:{i + 2}: {cx},{cy} = {xy[i, 0]:g}, {xy[i, 1]:g} is not a longitude/latitude "
                             "(lon -180..360, lat -90..90)", path)
    part = header.get("part")
    if part is None:
        return [xy], col_crs
    keys = [row[part] for row in rows]
    order = list(dict.fromkeys(keys))
    return [xy[[k == key for k in keys]] for key in order], col_crs


def _read_ogr(path: Path, layer: str | None) -> tuple[list[np.ndarray], CRS]:
    import pyogrio
    import pyogrio.raw
    import shapely

    try:
        layers = [str(name) for name, _ in pyogrio.list_layers(path)]
    except Exception as exc:  # noqa: BLE001 -- GDAL raises many types for unreadable files
        raise InputError(f"{path}: GDAL cannot open it as a vector file: {exc}", path) from None
    if layer is None:
        layer = _pick_layer(path, layers)
    elif layer not in layers:
        raise InputError(f"{path}: no layer {layer!r}; layers are {layers}", path)
    try:
        meta, _, geometry, _ = pyogrio.raw.read(path, layer=layer, read_geometry=True)
    except Exception as exc:  # noqa: BLE001 -- GDAL raises many types for unreadable layers
        raise InputError(f"{path}: cannot read layer {layer!r}: {exc}", path) from None
    src = meta.get("crs")
    if src is None:
        raise InputError(f"{path}: layer {layer!r} has no CRS; add one (e.g. ogr2ogr -a_srs)", path)
    try:
        geoms = shapely.from_wkb(geometry)
    except shapely.errors.GEOSException as exc:  # e.g. a LineString of one point
        raise InputError(f"{path}: layer {layer!r} holds an invalid geometry ({printable(exc).strip()[:160]})", path) from None
    parts: list[np.ndarray] = []
    points: list[np.ndarray] = []
    for g in geoms:
        if g is None or g.is_empty:
            continue
        kind = g.geom_type
        if kind == "LineString":
            parts.append(np.asarray(g.coords)[:, :2])
        elif kind == "MultiLineString":
            parts += [np.asarray(p.coords)[:, :2] for p in g.geoms]
        elif kind == "Point":
            points.append(np.asarray(g.coords)[0, :2])
        elif kind == "MultiPoint":
            points += [np.asarray(p.coords)[0, :2] for p in g.geoms]
        elif kind == "GeometryCollection":
            parts += [np.asarray(p.coords)[:, :2] for p in g.geoms if p.geom_type == "LineString"]
    if not parts and len(points) >= 2:
        parts = [np.array(points)]
    if not parts:
        raise InputError(f"{path}: layer {layer!r} holds no line geometry (route needs a LineString)", path)
    return parts, CRS.from_user_input(src)


def _pick_layer(path: Path, layers: list[str]) -> str:
    if not layers:
        raise InputError(f"{path}: the file holds no layers", path)
    if path.suffix.lower() == ".gpx":
        import pyogrio

        # Tracks are what a logger records; routes are planned; either is a centreline.
        for name in ("tracks", "routes", "track_points", "route_points"):
            if name in layers and pyogrio.read_info(path, layer=name, force_feature_count=True)["features"] > 0:
                return name
        raise InputError(f"{path}: GPX file has no tracks or routes", path)
    if len(layers) > 1:
        import pyogrio

        lines = [
            name for name in layers
            if "Line" in (pyogrio.read_info(path, layer=name).get("geometry_type") or "")
        ]
        if len(lines) == 1:
            return lines[0]
        raise InputError(f"{path}: several layers {layers}; say which one is the route (layer=...)", path)
    return layers[0]


def _join(parts: list[np.ndarray], path: Path) -> tuple[np.ndarray, list[int]]:
    """The parts as one line, and the index where each part after the first starts in it."""
    parts = [p for p in parts if len(p) > 0]
    if not parts:
        raise InputError(f"{path}: the route is empty", path)
    if len(parts) > 1:
        # Orient the first part so that it ends where the second part is.
        ends_to_next = np.hypot(*(parts[1][[0, -1]][:, None, :] - parts[0][[0, -1]][None]).transpose(2, 0, 1))
        if ends_to_next[:, 0].min() < ends_to_next[:, 1].min():
            parts[0] = parts[0][::-1]
    out = [parts[0]]
    for part in parts[1:]:
        end = out[-1][-1]
        if np.hypot(*(part[-1] - end)) < np.hypot(*(part[0] - end)):
            part = part[::-1]
        out.append(part)
    starts = np.cumsum([len(p) for p in out])[:-1].tolist()
    return np.concatenate(out), starts


def _drop_repeats(xy: np.ndarray) -> np.ndarray:
    step_m = np.hypot(*np.diff(xy, axis=0).T)
    return xy[np.concatenate([[True], step_m >= _MIN_VERTEX_SPACING_M])]
