"""Building footprints of the sample cities: the one geometry the DSM, the drive renderer and the
exact horizon reference share.

A footprint is a flat-roofed prism: a simple polygon (no holes) in the project CRS, standing on
``ground_m`` with its roof at ``roof_m`` (both absolute heights in metres).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from geoloc_studio.errors import InputError


class BuildingFootprint(NamedTuple):
    """One building. ``xy_m`` is the exterior ring, (k, 2) float64, not closed (first != last)."""

    xy_m: np.ndarray
    ground_m: float
    roof_m: float

    @property
    def height_m(self) -> float:
        return self.roof_m - self.ground_m


def load_buildings(path: str | Path) -> list[BuildingFootprint]:
    """Read footprints from a GeoJSON FeatureCollection of Polygons with ``ground_m`` and ``roof_m``.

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
    out: list[BuildingFootprint] = []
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
            roof_m = float(props["roof_m"])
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
        out.append(BuildingFootprint(np.ascontiguousarray(ring[:, :2]), ground_m, roof_m))
    return out


def footprints_to_arrays(buildings: list[BuildingFootprint]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
