"""GeoJSON (RFC 7946): the mode layer and the map coverage in WGS84 longitude/latitude.

RFC 7946 has no ``crs`` member: coordinates are always WGS84 longitude, latitude (section 4),
given here to 7 decimals (~1 cm), polygon rings counter-clockwise (section 3.1.6).
"""

from __future__ import annotations

import json

import numpy as np

from geoloc_studio.export import layers
from geoloc_studio.export.registry import Exporter
from geoloc_studio.export.wgs84 import to_lonlat


def _coords(ctx, xy_m) -> list:
    return np.round(to_lonlat(ctx.crs, np.asarray(xy_m)), 7).tolist()


def _polygon(ctx, poly) -> list:
    from shapely.geometry.polygon import orient

    poly = orient(poly, sign=1.0)  # exterior counter-clockwise, holes clockwise
    return [_coords(ctx, np.asarray(poly.exterior.coords)[:, :2])] + \
           [_coords(ctx, np.asarray(r.coords)[:, :2]) for r in poly.interiors]


def feature_collection(ctx) -> dict:
    features = []
    for geom, row in zip(*layers.route_modes(ctx)):
        features.append({"type": "Feature", "properties": {"layer": "route_modes", **row},
                         "geometry": {"type": "LineString", "coordinates": _coords(ctx, np.asarray(geom.coords))}})
    for geom, row in zip(*layers.map_coverage(ctx)):
        features.append({"type": "Feature", "properties": {"layer": "map_coverage", **row},
                         "geometry": {"type": "MultiPolygon", "coordinates": [_polygon(ctx, p) for p in geom.geoms]}})
    return {"type": "FeatureCollection", "features": features}


def write(ctx, out, options: dict) -> list[str]:
    fc = feature_collection(ctx)
    out.write(json.dumps(fc, indent=None, separators=(",", ":"), allow_nan=False))
    out.write("\n")
    n = {k: sum(1 for f in fc["features"] if f["properties"]["layer"] == k) for k in ("route_modes", "map_coverage")}
    return [f"GeoJSON (RFC 7946, WGS84 lon/lat): {n['route_modes']} route_modes, {n['map_coverage']} map_coverage features"]


EXPORTER = Exporter(name="geojson", description="GeoJSON (RFC 7946, WGS84): mode layer + map coverage",
                    write=write, suffix=".geojson")
