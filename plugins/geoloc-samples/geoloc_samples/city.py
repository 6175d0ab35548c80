"""Building footprints of the sample cities: the one geometry the DSM, the drive renderer and the
exact horizon reference share.

A footprint is a flat-roofed prism: a simple polygon (no holes) in the project CRS, standing on
``ground_m`` with its roof at ``roof_m`` (both absolute heights in metres).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from geoloc_studio.errors import InputError


@dataclass
class Building:
    """One flat-roofed building, the one type the city generator, the renderer and the exact
    horizon reference share. ``polygon`` is its shapely footprint (a Polygon; the renderer also
    takes a MultiPolygon) in the project CRS; ``id`` seeds its facade textures; ``district`` and
    ``canyon`` are the urban_canyon generator's labels."""

    polygon: object
    ground_m: float
    roof_m: float
    id: int = 0
    district: str | None = None
    canyon: str | None = None

    @property
    def height_m(self) -> float:
        # Heights are stored to the centimetre; rounding takes out the subtraction's float noise.
        return round(self.roof_m - self.ground_m, 2)

    @property
    def xy_m(self) -> np.ndarray:
        """The exterior ring, (k, 2) float64, not closed (first != last)."""
        return np.ascontiguousarray(np.asarray(self.polygon.exterior.coords, dtype=np.float64)[:-1, :2])


def load_buildings(path: str | Path) -> list[Building]:
    """Read footprints from a GeoJSON FeatureCollection of Polygons with ``ground_m`` and ``roof_m``
    (or ``height_m`` above the ground); ``id`` is the feature's index.

    Coordinates are returned as stored (the file's CRS, EPSG:27700 for urban_canyon); the ring's
    closing vertex is dropped. Raises `InputError` naming the file and the first bad feature.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: building footprints file not found", path) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a readable GeoJSON file ({exc})", path) from None
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise InputError(f"{path}: expected a GeoJSON FeatureCollection", path)
    out: list[Building] = []
    for i, feat in enumerate(doc.get("features", [])):
        where = f"{path}: feature {i}"
        try:
            geom = feat["geometry"]
            props = feat["properties"]
            if geom["type"] != "Polygon":
                raise InputError(f"{where}: geometry is {geom['type']}, expected Polygon", path)
            if len(geom["coordinates"]) != 1:
                raise InputError(f"{where}: polygon has holes; footprints must be simple", path)
            ring = np.asarray(geom["coordinates"][0], dtype=np.float64)
            ground_m = float(props["ground_m"])
            roof_m = float(props["roof_m"]) if "roof_m" in props else ground_m + float(props["height_m"])
        except InputError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{where}: missing or malformed geometry/ground_m/roof_m ({exc!r})", path) from None
        if ring.ndim != 2 or ring.shape[1] < 2 or len(ring) < 4:
            raise InputError(f"{where}: polygon ring needs at least 3 distinct (x, y) vertices", path)
        if np.array_equal(ring[0], ring[-1]):
            ring = ring[:-1]
        if not roof_m > ground_m:
            raise InputError(f"{where}: roof_m = {roof_m} must be above ground_m = {ground_m}", path)
        out.append(Building(shapely.Polygon(ring[:, :2]), ground_m, roof_m, i))
    return out


def footprints_to_arrays(buildings: list[Building]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flatten footprints into wall segments for vectorised ray tests.

    Returns ``(seg_m (n, 2, 2), roof_m (n,), building_index (n,))``: every edge of every ring,
    with the roof height and index of the building it belongs to.
    """
    segs, roofs, idx = [], [], []
    for i, b in enumerate(buildings):
        ring = b.xy_m
        seg = np.stack([ring, np.roll(ring, -1, axis=0)], axis=1)
        segs.append(seg)
        roofs.append(np.full(len(ring), b.roof_m))
        idx.append(np.full(len(ring), i, dtype=np.int64))
    if not segs:
        return np.zeros((0, 2, 2)), np.zeros(0), np.zeros(0, dtype=np.int64)
    return np.concatenate(segs), np.concatenate(roofs), np.concatenate(idx)
