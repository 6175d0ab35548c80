"""Project CRS -> WGS84 longitude/latitude for the formats that carry geographic coordinates."""

from __future__ import annotations

import numpy as np


def to_lonlat(crs: str, xy_m: np.ndarray) -> np.ndarray:
    """(k, 2) project-CRS metres -> (k, 2) longitude, latitude in degrees (WGS84, axis order lon/lat)."""
    from pyproj import Transformer

    tr = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    lon, lat = tr.transform(np.asarray(xy_m)[:, 0], np.asarray(xy_m)[:, 1])
    return np.column_stack([lon, lat])
