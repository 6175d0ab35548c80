"""A decimated overview of a project's DSM tiles: one north-up grid for maps and previews."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class HeightGrid:
    """A north-up grid: ``values[r, c]`` is at x = x0 + (c + .5) res, y = y0 - (r + .5) res (working CRS)."""

    values: np.ndarray  # float32, nan where no tile covers
    x0_m: float
    y0_m: float
    res_m: float
    ground_m: float = 0.0  # ground height to subtract from ``values`` (0 when they are above ground)


def _bounds_and_res(paths: list) -> tuple[tuple[float, float, float, float], float]:
    import rasterio

    from geoloc_studio.errors import InputError

    boxes, res = [], []
    for p in paths:
        try:
            with rasterio.open(p) as ds:
                boxes.append(tuple(ds.bounds))
                res.append(abs(ds.res[0]))
        except rasterio.errors.RasterioIOError as exc:
            raise InputError(f"{p}: cannot read the raster: {exc}", p) from None
    box = (min(b[0] for b in boxes), min(b[1] for b in boxes), max(b[2] for b in boxes), max(b[3] for b in boxes))
    return box, min(res)


def _mosaic(paths: list, box: tuple[float, float, float, float], step: float, resampling: str) -> np.ndarray:
    """Tiles resampled onto the grid of ``box`` with cells of ``step`` metres (nan where none covers)."""
    import rasterio
    from rasterio.enums import Resampling
    from rasterio.windows import from_bounds

    x0, y0, x1, y1 = box
    w = max(int(np.ceil((x1 - x0) / step)), 1)
    h = max(int(np.ceil((y1 - y0) / step)), 1)
    out = np.full((h, w), np.nan, dtype=np.float32)
    for p in paths:
        with rasterio.open(p) as ds:
            b = ds.bounds
            lf, bt, r, tp = max(b.left, x0), max(b.bottom, y0), min(b.right, x1), min(b.top, y1)
            if r <= lf or tp <= bt:
                continue
            c0 = int(np.floor((lf - x0) / step))
            r0 = int(np.floor((y1 - tp) / step))
            tw = min(max(int(round((r - lf) / step)), 1), w - c0)
            th = min(max(int(round((tp - bt) / step)), 1), h - r0)
            data = ds.read(
                1, out_shape=(th, tw), resampling=getattr(Resampling, resampling),
                window=from_bounds(lf, bt, r, tp, ds.transform), masked=True,
            )
            tile = np.ma.filled(data.astype(np.float32), np.nan)
            dst = out[r0 : r0 + th, c0 : c0 + tw]
            np.copyto(dst, tile, where=np.isfinite(tile))
    return out


def read_height_overview(dsm_paths: list, dtm_path=None, max_px: int = 800) -> HeightGrid:
    """The DSM tiles mosaicked onto one decimated north-up grid of at most ``max_px`` a side
    (cells averaged), for overview maps.

    With a DTM (resampled onto the same grid) the values are heights above ground and
    ``ground_m`` is 0; without one they are the DSM heights and ``ground_m`` its 5th percentile.
    """
    box, res = _bounds_and_res(dsm_paths)
    step = max(res, max(box[2] - box[0], box[3] - box[1]) / max_px)
    dsm = _mosaic(dsm_paths, box, step, "average")
    if dtm_path is not None:
        _bounds_and_res([dtm_path])
        dtm = _mosaic([dtm_path], box, step, "average")
        ground = np.where(np.isfinite(dtm), dtm, np.nanpercentile(dsm, 5) if np.isfinite(dsm).any() else 0.0)
        return HeightGrid(dsm - ground, box[0], box[3], step, 0.0)
    finite = dsm[np.isfinite(dsm)]
    return HeightGrid(dsm, box[0], box[3], step, float(np.percentile(finite, 5)) if finite.size else 0.0)
