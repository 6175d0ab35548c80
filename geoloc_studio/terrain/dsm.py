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

    def __init__(self, paths, crs=None, kind: str = "DSM"):
        raw = [str(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
        if not raw:
            raise InputError(f"no {kind} tiles given")
        # GDAL virtual paths (/vsicurl/https://..., /vsis3/..., /vsizip/...) go to GDAL as given:
        # they do not exist on the local file system, and Path would fold their "//".
        paths = [Path(p) for p in raw]
        self.paths = paths
        self.kind = kind
        self._datasets = []
        try:
            for r, p in zip(raw, paths):
                ds = open_raster(r if r.startswith("/vsi") else p, kind)
                self._datasets.append(ds)
                raster_grid_problem(ds, p, kind, raise_it=True)
            target = CRS.from_user_input(crs) if crs is not None else CRS.from_wkt(self._datasets[0].crs.to_wkt())
            if not target.is_projected:
                raise InputError(f"{paths[0]}: {kind} CRS {target.to_string()} is not projected (metres needed)", paths[0])
            self.crs = target
            self._sources = []
            for ds in self._datasets:
                if same_crs(ds.crs, target):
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
        from geoloc_studio.budget import require_memory

        cells = max(0.0, (right - left) / res + 2) * max(0.0, (top - bottom) / res + 2)
        # float32 heights, the merge's masked copy and the horizon's block maxima (float64)
        require_memory(cells * 4 * 5, f"{self.paths[0]}: a {self.kind} window of {cells:,.0f} cells of {res:g} m",
                       "use a coarser DSM (gdalwarp -tr) or a smaller max_distance_m", self.paths[0])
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
        problem = height_problem(band, f"{self.paths[0] if len(self.paths) == 1 else ', '.join(map(str, self.paths))}",
                                 self.kind)
        if problem:
            raise InputError(problem, self.paths[0])
        return DsmWindow(band, transform, self.crs)


def same_crs(raster_crs, crs: CRS) -> bool:
    """Whether a raster's CRS is ``crs``: equal definitions, or the same authority code.

    GDAL's and pyproj's EPSG databases can differ in an old name (rasterio's wheel writes EPSG:3067
    as "EUREF-FIN / TM35FIN", pyproj's reads "ETRS89 / TM35FIN"), and pyproj then calls the two
    unequal: warping such a tile onto its own grid cost the Helsinki network half its read time.
    """
    theirs = CRS.from_wkt(raster_crs.to_wkt())
    if theirs == crs:
        return True
    code = raster_crs.to_authority() if hasattr(raster_crs, "to_authority") else None
    return code is not None and code[0] == "EPSG" and crs.to_authority() == tuple(code)


#: Surface heights a DSM or DTM on Earth can hold (the Dead Sea shore, -430 m, to above Everest).
MIN_HEIGHT_M, MAX_HEIGHT_M = -500.0, 9000.0


def open_raster(path: Path | str, kind: str = "DSM"):
    """``rasterio.open`` with every failure (missing, a folder, not a raster, a symlink loop) worded.
    A GDAL virtual path (a ``str`` starting ``/vsi``) goes to GDAL as given."""
    if isinstance(path, str) and path.startswith("/vsi"):
        try:
            return rasterio.open(path)
        except (rasterio.errors.RasterioError, OSError, RuntimeError) as exc:
            raise InputError(f"{path}: not a readable raster ({str(exc)[:200]})", path) from None
    path = Path(path)
    try:
        exists = path.exists()
    except OSError as exc:
        raise InputError(f"{path}: {kind} tile cannot be reached ({exc.strerror or exc})", path) from None
    if not exists:
        raise InputError(f"{path}: {kind} tile not found", path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder, not a {kind} GeoTIFF", path)
    try:
        return rasterio.open(path)
    except (rasterio.errors.RasterioError, OSError, RuntimeError) as exc:
        raise InputError(f"{path}: not a readable raster ({str(exc)[:200]})", path) from None


def raster_grid_problem(ds, path: Path, kind: str = "DSM", raise_it: bool = False) -> str | None:
    """Why a raster cannot be a height grid (no CRS, geographic, rotated, not one band of numbers)."""
    problem = None
    if ds.crs is None:
        problem = f"{path}: {kind} has no CRS (assign one, e.g. gdal_edit.py -a_srs EPSG:27700)"
    elif not CRS.from_wkt(ds.crs.to_wkt()).is_projected:
        problem = (f"{path}: {kind} CRS {CRS.from_wkt(ds.crs.to_wkt()).to_string()} is not projected (geographic); heights need a "
                   "grid in metres (reproject with gdalwarp -t_srs to a projected CRS)")
    elif ds.transform.b != 0 or ds.transform.d != 0:
        problem = f"{path}: the {kind} grid is rotated; rotated rasters are not supported (gdalwarp it north-up)"
    elif ds.transform.a <= 0 or ds.transform.e >= 0:
        problem = f"{path}: the {kind} grid is not north-up (pixel size {ds.transform.a:g}, {ds.transform.e:g})"
    elif ds.width < 1 or ds.height < 1 or ds.count < 1:
        problem = f"{path}: the {kind} has no cells"
    elif np.dtype(ds.dtypes[0]).kind not in "iuf":
        problem = f"{path}: the {kind} band holds {ds.dtypes[0]} values, not heights"
    if problem and raise_it:
        raise InputError(problem, path)
    return problem


def height_problem(z_m: np.ndarray, where: str, kind: str = "DSM") -> str | None:
    """Why these heights cannot be a surface on Earth: infinities or values outside -500..9000 m
    (damaged tiles, wrong units, an unset nodata value); None when they can."""
    finite = np.isfinite(z_m)
    n_inf = int(np.isinf(z_m).sum())
    if n_inf:
        return f"{where}: {n_inf} {kind} cell(s) hold infinite heights: a damaged tile"
    if not finite.any():
        return None
    vals = z_m[finite]
    lo, hi = float(vals.min()), float(vals.max())
    if lo < MIN_HEIGHT_M or hi > MAX_HEIGHT_M:
        bad = int(((vals < MIN_HEIGHT_M) | (vals > MAX_HEIGHT_M)).sum())
        return (f"{where}: {bad} {kind} cell(s) hold heights outside {MIN_HEIGHT_M:g}..{MAX_HEIGHT_M:g} m "
                f"(from {lo:.4g} to {hi:.4g} m): a damaged tile, heights not in metres, or an unset nodata value")
    return None


def open_dsm(paths, crs=None, kind: str = "DSM") -> DsmMosaic:
    """Open DSM (or DTM) tiles (paths or one path) as a :class:`DsmMosaic` in ``crs``."""
    return DsmMosaic(paths, crs=crs, kind=kind)


#: How far above the antenna the DSM cell under it may stand and still be taken as ground the
#: low-percentile estimate missed (a kerb, a quay edge, the road rising within the disc, a vehicle
#: in the survey) rather than something over the road: a bridge deck (>= 4.5 m clearance), a
#: tree crown or a building stands higher.
LOW_STEP_M = 2.0


@dataclass(frozen=True)
class AntennaHeights:
    """Antenna heights over the ground, and how the DSM cell under each antenna was treated."""

    z_m: np.ndarray  # (n,) antenna height, nan where the ground is unknown
    lifted_m: np.ndarray  # (n,) how far the antenna was raised onto the DSM cell under it (0: not)
    surface_m: np.ndarray  # (n,) top of the DSM cell under the antenna, nan where nodata

    @property
    def covered(self) -> np.ndarray:
        """(n,) bool: the DSM cell under the antenna reaches it (the sky is shut all round)."""
        with np.errstate(invalid="ignore"):
            return self.surface_m >= self.z_m


def antenna_heights_m(dsm: DsmWindow, x_m, y_m, ground_m, antenna_height_m: float,
                      low_step_m: float = LOW_STEP_M) -> AntennaHeights:
    """The antenna ``antenna_height_m`` over ``ground_m``, unless the DSM cell under it is a low step.

    The horizon takes the antenna's own cell as a solid block: with its top at or above the
    antenna, every ray starts inside it and the sky is shut in every direction. Where that top is
    at most ``low_step_m`` above the antenna, the ground estimate missed a step (measured on a 1 m
    DSM of Gothenburg: a street 2 m above the quay beside it, whose 10th percentile put the
    antenna 0.5 m under the street's own surface), so the antenna stands on that cell instead.
    Higher cells stay what they are, an obstruction over the road, and are reported as ``covered``.
    """
    ground = np.asarray(ground_m, dtype=np.float64)
    z = ground + antenna_height_m
    own = dsm.sample(x_m, y_m)
    with np.errstate(invalid="ignore"):
        step = (own >= z) & (own <= z + low_step_m)
    lifted = np.where(step, own + antenna_height_m - z, 0.0)
    return AntennaHeights(z + lifted, lifted, own)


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
