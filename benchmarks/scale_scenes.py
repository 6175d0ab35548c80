"""A second network of another kind than the Helsinki sample: a grid city of tall blocks.

Manhattan-like: ``blocks`` x ``blocks`` blocks at a 100 m pitch (80 m of buildings, 20 m streets),
each block cut into four lots of random heights (lognormal, median 45 m, 12-180 m), inside 500 m
of low-rise (12 m) surroundings so that 500 m horizons stay inside the DSM. 1 m cells in UTM 18N
(EPSG:32618). The network is every street centre line, with a vertex at every crossing, so it
splits into one edge per block side.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

X0, Y0 = 585_000.0, 4_510_000.0  # south-west corner of the grid, EPSG:32618
PITCH_M, STREET_M, MARGIN_M, GROUND_M = 100.0, 20.0, 520.0, 10.0


def grid_city(folder: Path, blocks: int = 12, seed: int = 7) -> tuple[Path, Path]:
    """Write ``dsm.tif`` and ``roads.geojson`` into ``folder``; return their paths."""
    import rasterio
    from rasterio.transform import from_origin

    rng = np.random.default_rng(seed)
    size = int(blocks * PITCH_M + STREET_M + 2 * MARGIN_M)
    z = np.full((size, size), GROUND_M, np.float32)
    # low-rise surroundings: 12 m houses on a 30 m pitch, 10 m gardens between them
    yy, xx = np.mgrid[0:size, 0:size]
    z[((xx % 30) < 20) & ((yy % 30) < 20)] = GROUND_M + 12.0
    off = int(MARGIN_M)
    z[off:off + int(blocks * PITCH_M + STREET_M), off:off + int(blocks * PITCH_M + STREET_M)] = GROUND_M
    half = int((PITCH_M - STREET_M) / 2)
    for bi in range(blocks):
        for bj in range(blocks):
            r0 = off + int(STREET_M + bi * PITCH_M)
            c0 = off + int(STREET_M + bj * PITCH_M)
            for dr in (0, half):
                for dc in (0, half):
                    h = float(np.clip(rng.lognormal(np.log(45.0), 0.6), 12.0, 180.0))
                    z[r0 + dr:r0 + dr + half, c0 + dc:c0 + dc + half] = GROUND_M + h
    folder.mkdir(parents=True, exist_ok=True)
    dsm = folder / "dsm.tif"
    west, north = X0 - MARGIN_M, Y0 - MARGIN_M + size
    with rasterio.open(dsm, "w", driver="GTiff", width=size, height=size, count=1, dtype="float32", crs="EPSG:32618",
                       transform=from_origin(west, north, 1.0, 1.0), tiled=True, blockxsize=256, blockysize=256,
                       compress="deflate", nodata=np.nan) as ds:
        ds.write(z, 1)
    # Rows of the array run south from the north edge: the grid's street k is at y = Y0 + c + k * pitch.
    centre = STREET_M / 2
    top = blocks * PITCH_M + STREET_M
    ticks = [centre + k * PITCH_M for k in range(blocks + 1)]
    feats = []
    for k, t in enumerate(ticks):
        for name, coords in ((f"street {k}", [[X0 + u, Y0 + top - t] for u in ticks]),
                             (f"avenue {k}", [[X0 + t, Y0 + top - u] for u in ticks])):
            feats.append({"type": "Feature", "properties": {"name": name, "highway": "primary"},
                          "geometry": {"type": "LineString", "coordinates": coords}})
    roads = folder / "roads.geojson"
    roads.write_text(json.dumps({"type": "FeatureCollection", "features": feats,
                                 "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32618"}}}))
    return dsm, roads
