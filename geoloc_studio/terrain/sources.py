"""DSMs made by ``dsm_sources`` plugins (e.g. building footprints extruded), as DsmWindows or GeoTIFFs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from geoloc_studio.errors import InputError
from geoloc_studio.terrain.dsm import DsmWindow


def dsm_from_source(kind: str, path: str | Path, **options) -> DsmWindow:
    """The DSM that the installed ``dsm_sources`` plugin ``kind`` makes from ``path``.

    ``options`` go to the plugin (for ``footprints``: ``crs``, ``cell_m``, ``bounds``, ``pad_m``,
    ``ground_m``/``dtm``, ``level_height_m``, ``default_height_m``). The plugin is imported now.
    """
    from pyproj import CRS

    from geoloc_studio import plugins

    build = plugins.load(plugins.DSM_SOURCES, kind)
    if build is None:
        names = [p.name for p in plugins.installed(plugins.DSM_SOURCES)[plugins.DSM_SOURCES]]
        broken = [p for p in plugins.problems() if p.group == plugins.DSM_SOURCES and p.name == kind]
        why = f"the plugin is broken ({broken[0].error})" if broken else \
            f"installed DSM sources: {', '.join(names) or 'none'} (pip install plugins/geoloc-dsm-footprints)"
        raise InputError(f"{path}: no DSM source {kind!r}: {why}", Path(path))
    try:
        z, transform, crs = build(Path(path), **options)
    except ValueError as exc:  # the plugin's own errors name the file and the problem
        raise InputError(str(exc), Path(path)) from None
    return DsmWindow(np.asarray(z, dtype=np.float32), transform, CRS.from_user_input(crs))


def write_dsm_tif(path: str | Path, dsm: DsmWindow, description: str = "surface height, m") -> None:
    """Write ``dsm`` as a tiled, compressed float32 GeoTIFF (nodata nan), atomically."""
    import rasterio

    from geoloc_studio.fsutil import atomic_path

    rows, cols = dsm.z_m.shape
    with atomic_path(path) as tmp, rasterio.open(
            tmp, "w", driver="GTiff", width=cols, height=rows, count=1, dtype="float32", crs=dsm.crs,
            transform=dsm.transform, nodata=np.nan, compress="deflate", predictor=3,
            tiled=rows >= 256 and cols >= 256) as dst:
        dst.write(dsm.z_m.astype(np.float32), 1)
        dst.set_band_description(1, description)
