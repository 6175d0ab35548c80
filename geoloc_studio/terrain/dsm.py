"""DSM tiles as one mosaic, read by window; robust ground heights under the antenna."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rasterio
import rasterio.merge
from pyproj import CRS
from rasterio.transform import Affine
from rasterio.vrt import WarpedVRT

from geoloc_studio.errors import InputError


@dataclass
class DsmWindow:
    """A north-up block of surface heights in metres; nan where there is no data."""

    z_m: np.ndarray  # (rows, cols) float32
    transform: Affine
    crs: CRS

    @property
    def cell_m(self) -> tuple[float, float]:
        return abs(self.transform.a), abs(self.transform.e)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        rows, cols = self.z_m.shape
        x0, y0 = self.transform.c, self.transform.f
        return x0, y0 + self.transform.e * rows, x0 + self.transform.a * cols, y0

    def pixel(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """Continuous (row, col) of points: cell (i, j) spans [i, i+1) x [j, j+1)."""
        col = (np.asarray(x_m) - self.transform.c) / self.transform.a
        row = (np.asarray(y_m) - self.transform.f) / self.transform.e
        return row, col

    def sample(self, x_m, y_m) -> np.ndarray:
        """Height of the cell under each point (nan outside or on nodata)."""
        row, col = self.pixel(x_m, y_m)
        r, c = np.floor(row).astype(np.int64), np.floor(col).astype(np.int64)
        rows, cols = self.z_m.shape
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        out = np.full(np.shape(r), np.nan, dtype=np.float64)
        out[inside] = self.z_m[r[inside], c[inside]]
        return out


class DsmMosaic:
    """One or many GeoTIFF tiles read as a single surface in one projected CRS.

    Tiles in another CRS than ``crs`` (default: the first tile's) are warped on the fly
    (bilinear). Nothing is read until :meth:`read` asks for a window.
    """

    def __init__(self, paths, crs=None):
        raw = [str(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
        if not raw:
            raise InputError("no DSM tiles given")
        # GDAL virtual paths (/vsicurl/https://..., /vsis3/..., /vsizip/...) go to GDAL as given:
        # they do not exist on the local file system, and Path would fold their "//".
        paths = [Path(p) for p in raw]
        self.paths = paths
        self._datasets = []
        try:
            for r, p in zip(raw, paths):
                virtual = r.startswith("/vsi")
                if not virtual and not p.exists():
                    raise InputError(f"{p}: DSM tile not found", p)
                try:
                    ds = rasterio.open(r if virtual else p)
                except rasterio.errors.RasterioError as exc:
                    raise InputError(f"{p}: not a readable raster ({exc})", p) from None
                self._datasets.append(ds)
                if ds.crs is None:
                    raise InputError(f"{p}: DSM has no CRS", p)
            target = CRS.from_user_input(crs) if crs is not None else CRS.from_wkt(self._datasets[0].crs.to_wkt())
            if not target.is_projected:
                raise InputError(f"{paths[0]}: DSM CRS {target.to_string()} is not projected (metres needed)", paths[0])
            self.crs = target
            self._sources = []
            for p, ds in zip(paths, self._datasets):
                if ds.transform.b != 0 or ds.transform.d != 0:
                    raise InputError(f"{p}: rotated rasters are not supported", p)
                if CRS.from_wkt(ds.crs.to_wkt()) == target:
                    self._sources.append(ds)
                else:
                    self._sources.append(WarpedVRT(ds, crs=target.to_wkt(), resampling=rasterio.enums.Resampling.bilinear))
        except BaseException:
            self.close()
            raise
        self.cell_m = min(abs(s.transform.a) for s in self._sources)

    def close(self) -> None:
        for ds in getattr(self, "_sources", []):
            if isinstance(ds, WarpedVRT):
                ds.close()
        for ds in self._datasets:
            ds.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        b = np.array([s.bounds for s in self._sources])
        return float(b[:, 0].min()), float(b[:, 1].min()), float(b[:, 2].max()), float(b[:, 3].max())

    def read(self, bounds: tuple[float, float, float, float]) -> DsmWindow:
        """Heights inside ``(left, bottom, right, top)`` at the finest tile resolution.

        Only the tiles' parts inside the window are read. Areas no tile covers are nan.
        """
        left, bottom, right, top = bounds
        res = self.cell_m
        # Snap to the first tile's grid so cells are not resampled when tiles share a grid.
        t0 = self._sources[0].transform
        left = t0.c + np.floor((left - t0.c) / res) * res
        top = t0.f - np.floor((t0.f - top) / res) * res
        try:
            z, transform = rasterio.merge.merge(
                self._sources, bounds=(left, bottom, right, top), res=(res, res),
                nodata=np.nan, dtype="float32", masked=True,
            )
        except (rasterio.errors.RasterioError, ValueError) as exc:
            raise InputError(f"{self.paths[0]}: cannot read the DSM window ({exc})", self.paths[0]) from None
        band = np.ma.filled(z[0].astype(np.float32), np.nan)
        return DsmWindow(band, transform, self.crs)


def open_dsm(paths, crs=None) -> DsmMosaic:
    """Open DSM tiles (paths or one path) as a :class:`DsmMosaic` in ``crs``."""
    return DsmMosaic(paths, crs=crs)


def robust_ground_m(dsm: DsmWindow, x_m, y_m, radius_m: float = 4.0, percentile: float = 10.0) -> np.ndarray:
    """Ground height under each point from the DSM alone: a low percentile of the cells within ``radius_m``.

    A car, a tree crown or a narrow bridge over the road covers part of the disc only, so the
    low percentile still finds the road surface; a structure wider than the disc is not seen
    through. nan where fewer than a quarter of the disc's cells have data.
    """
    cw, ch = dsm.cell_m
    kr, kc = int(np.ceil(radius_m / ch)), int(np.ceil(radius_m / cw))
    dr, dc = np.mgrid[-kr : kr + 1, -kc : kc + 1]
    disc = (dr * ch) ** 2 + (dc * cw) ** 2 <= radius_m**2 + 1e-9
    dr, dc = dr[disc], dc[disc]
    row, col = dsm.pixel(x_m, y_m)
    r = np.floor(np.atleast_1d(row)).astype(np.int64)[:, None] + dr
    c = np.floor(np.atleast_1d(col)).astype(np.int64)[:, None] + dc
    rows, cols = dsm.z_m.shape
    inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    vals = np.full(r.shape, np.nan, dtype=np.float32)
    vals[inside] = dsm.z_m[r[inside], c[inside]]
    enough = np.count_nonzero(~np.isnan(vals), axis=1) >= max(1, disc.sum() // 4)
    out = np.full(r.shape[0], np.nan)
    # np.percentile over the whole (points, disc) block at once; nanpercentile, which loops over
    # rows in Python, only for the points whose disc holds nodata (same values either way).
    full = enough & ~np.isnan(vals).any(axis=1)
    if full.any():
        out[full] = np.percentile(vals[full], percentile, axis=1)
    partial = enough & ~full
    if partial.any():
        out[partial] = np.nanpercentile(vals[partial], percentile, axis=1)
    return out
