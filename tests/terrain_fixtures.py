"""Small generated DSM scenes (real GeoTIFFs via rasterio) for the terrain and forecast tests."""

from __future__ import annotations

import numpy as np
import rasterio
from pyproj import CRS
from rasterio.features import rasterize
from rasterio.transform import from_origin
from shapely import affinity
from shapely.geometry import Point, box

from geoloc_studio.terrain.dsm import DsmWindow

X0, Y0 = 530000.0, 181000.0  # central London, British National Grid
CRS_BNG = CRS.from_epsg(27700)


def write_tif(path, z, transform, crs="EPSG:27700", nodata=-9999.0):
    z = np.where(np.isnan(z), nodata, z).astype("float32")
    with rasterio.open(path, "w", driver="GTiff", width=z.shape[1], height=z.shape[0], count=1, dtype="float32",
                       crs=crs, transform=transform, nodata=nodata) as ds:
        ds.write(z, 1)
    return path


def block_city(seed: int = 1, size_m: int = 1000, n_buildings: int = 250, ground_m: float = 10.0):
    """Random rotated box buildings on flat ground: (DsmWindow, polygons, roof heights, open points)."""
    rng = np.random.default_rng(seed)
    tr = from_origin(X0, Y0 + size_m, 1.0, 1.0)
    polys, roofs = [], []
    for _ in range(n_buildings):
        cx, cy = rng.uniform(40, size_m - 40, 2)
        w, h = rng.uniform(8, 40, 2)
        p = affinity.translate(affinity.rotate(box(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), rng.uniform(0, 90)),
                               X0, Y0)
        polys.append(p)
        roofs.append(ground_m + rng.uniform(5, 40))
    z = np.full((size_m, size_m), ground_m, np.float32)
    for p, roof in sorted(zip(polys, roofs), key=lambda q: q[1]):
        z[rasterize([(p, 1)], out_shape=z.shape, transform=tr, fill=0).astype(bool)] = roof
    pts = []
    while len(pts) < 30:
        px, py = rng.uniform(0.3 * size_m, 0.7 * size_m, 2) + np.array([X0, Y0])
        if not any(p.buffer(3).contains(Point(px, py)) for p in polys):
            pts.append((px, py))
    return DsmWindow(z, tr, CRS_BNG), polys, np.array(roofs), np.array(pts)
