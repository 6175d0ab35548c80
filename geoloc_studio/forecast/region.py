"""Regions: an availability raster for every street cell of a box, tiled into cluster tasks.

Stage shape (files to files): ``availability_map(DSM..., ELEMENTS..., bbox, spacing, OUT.tif)``
writes a Cloud-Optimised GeoTIFF with four float32 bands (nodata nan off the street):

1. minimum usable satellites over the time window,
2. availability: share of epochs with a fix (the route forecast's rule),
3. sky-view factor,
4. unknown: 1 where rays leave the DSM early where a hidden obstruction could matter.

A cell is a street cell when the DSM at its centre is open ground: within ``open_ground_m`` of
the DTM (or, without one, of the 5th percentile of the DSM within 30 m: give a DTM where
buildings are wider than 60 m). The grid is cut into square tiles of
``tile_cells``; each task reads its own DSM window, the tile grown by the horizon distance, so no
DSM goes through the scheduler and a tile's values do not depend on which worker or how many
computed it. Tiles are kept in ``OUT.tif.parts/`` until the raster is written, so a run resumes.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from geoloc_studio.errors import InputError

ALGORITHM_VERSION = "region-3"  # 2: satellite directions shared per 1 km cell; 3: the antenna stands on a low step
#: Without a DTM, a cell is open ground when the DSM is near the 5th percentile within this radius.
OPEN_GROUND_RADIUS_M = 30.0
BANDS = ("min usable satellites", "availability (share of epochs with a fix)", "sky-view factor",
         "unknown (1: rays leave the DSM where an obstruction could matter)")


@dataclass(frozen=True)
class RegionGrid:
    """Cells of ``spacing_m`` from the top-left corner (``x0_m``, ``y0_m``) of the box."""

    x0_m: float
    y0_m: float
    spacing_m: float
    cols: int
    rows: int

    @classmethod
    def over(cls, bbox, spacing_m: float) -> RegionGrid:
        xmin, ymin, xmax, ymax = bbox
        if not (xmax > xmin and ymax > ymin):
            raise InputError(f"--bbox {bbox}: XMAX must exceed XMIN and YMAX exceed YMIN")
        if not spacing_m > 0:
            raise InputError(f"--spacing-m must be > 0, not {spacing_m}")
        cols, rows = math.ceil((xmax - xmin) / spacing_m - 1e-9), math.ceil((ymax - ymin) / spacing_m - 1e-9)
        if cols * rows > 50_000_000:
            raise InputError(f"a {cols} x {rows} grid is too large; use a larger --spacing-m or a smaller --bbox")
        return cls(float(xmin), float(ymax), float(spacing_m), cols, rows)

    @property
    def transform(self):
        from rasterio.transform import from_origin

        return from_origin(self.x0_m, self.y0_m, self.spacing_m, self.spacing_m)

    def tiles(self, tile_cells: int) -> dict[str, tuple[int, int, int, int]]:
        """``"row_col"``: (row0, col0, rows, cols) of every tile, row-major."""
        out = {}
        for r0 in range(0, self.rows, tile_cells):
            for c0 in range(0, self.cols, tile_cells):
                out[f"{r0 // tile_cells}_{c0 // tile_cells}"] = (r0, c0, min(tile_cells, self.rows - r0),
                                                                 min(tile_cells, self.cols - c0))
        return out

    def centres(self, r0: int, c0: int, rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
        """x, y of the cell centres of a tile, (rows, cols) each."""
        x = self.x0_m + (c0 + np.arange(cols) + 0.5) * self.spacing_m
        y = self.y0_m - (r0 + np.arange(rows) + 0.5) * self.spacing_m
        return np.meshgrid(x, y)


def region_task(grid: RegionGrid, window: tuple[int, int, int, int], dsm_paths: list[str], dtm_path: str | None,
                crs_wkt: str, settings, open_ground_m: float, sky) -> dict[str, np.ndarray]:
    """Run on a worker: the four bands of one tile, from its own DSM window."""
    from geoloc_studio.forecast.points import forecast_points
    from geoloc_studio.terrain import open_dsm, robust_ground_m

    r0, c0, rows, cols = window
    x, y = grid.centres(r0, c0, rows, cols)
    x, y = x.ravel(), y.ravel()
    pad = settings.max_distance_m + 10.0
    bounds = (x.min() - pad, y.min() - pad, x.max() + pad, y.max() + pad)
    with open_dsm(dsm_paths, crs=crs_wkt) as mosaic:
        dsm = mosaic.read(bounds)
    surface = dsm.sample(x, y)
    if dtm_path:
        with open_dsm([dtm_path], crs=crs_wkt) as dtm:
            ground = dtm.read((x.min() - 5, y.min() - 5, x.max() + 5, y.max() + 5)).sample(x, y)
        street = np.isfinite(surface) & np.isfinite(ground) & (surface - ground <= open_ground_m)
    else:
        # The 4 m disc the route forecast stands the antenna on finds a roof's own surface in the
        # middle of a roof; the low percentile of a wider disc reaches the street beside it.
        wide = robust_ground_m(dsm, x, y, radius_m=OPEN_GROUND_RADIUS_M, percentile=5.0)
        street = np.isfinite(surface) & np.isfinite(wide) & (surface - wide <= open_ground_m)
        ground = robust_ground_m(dsm, x, y)
        street &= np.isfinite(ground)
    bands = np.full((4, rows * cols), np.nan, np.float32)
    idx = np.flatnonzero(street)
    if idx.size:
        pf = forecast_points(dsm, x[idx], y[idx], settings, sky, ground_m=ground[idx])
        bands[0, idx] = pf.min_usable
        bands[1, idx] = pf.availability
        bands[2, idx] = pf.sky_view_factor
        bands[3, idx] = pf.unknown
    return {"bands": bands.reshape(4, rows, cols)}


@dataclass
class RegionSummary:
    cols: int
    rows: int
    spacing_m: float
    street_cells: int
    street_km2: float
    denied_cells: int
    unknown_cells: int
    mean_availability: float
    tiles: int
    tiles_resumed: int
    workers: int
    seconds: float
    worker_cpu_s: float  # CPU time all workers spent on this run
    peak_worker_rss_mb: float

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def availability_map(dsm_paths, element_paths, bbox, spacing_m: float, output, settings, *, dtm_path=None,
                     crs=None, tile_cells: int = 32, open_ground_m: float = 1.0, workers: int | None = None,
                     scheduler: str | None = None, progress: Callable | None = None, max_hours: float | None = None,
                     note: Callable[[str], None] | None = None, cancel=None) -> RegionSummary:
    """Compute the availability raster of ``bbox`` (in ``crs``, default the first DSM's) into ``output``.

    ``cancel`` (a ``threading.Event``) stops the run between tiles (``CancelledError``); the
    tiles written so far stay for the next run to resume from.

    Work estimated above ``max_hours`` (default :data:`geoloc_studio.budget.DEFAULT_MAX_HOURS`)
    on the cluster's workers is refused before any tile starts; an estimate over a minute goes to ``note``."""

    from geoloc_studio.forecast.points import sky_inputs, task_time_check
    from geoloc_studio.scale.cluster import open_client, run_tasks, worker_usage
    from geoloc_studio.scale.tiles import PartStore, run_key

    t0 = time.perf_counter()
    output = Path(output)
    if output.suffix.lower() not in (".tif", ".tiff"):
        raise InputError(f"{output}: the output must be a .tif (a Cloud-Optimised GeoTIFF)", output)
    dsm_paths = [str(p) for p in dsm_paths]
    for p in [*element_paths, *([dtm_path] if dtm_path else [])]:
        if not Path(p).is_file():
            raise InputError(f"{p}: file not found", Path(p))
    from geoloc_studio.terrain import open_dsm

    with open_dsm(dsm_paths, crs=crs) as mosaic:  # checks every tile opens; the CRS of the run
        work_crs = mosaic.crs
        mb = mosaic.bounds
        cell_m = mosaic.cell_m
    if bbox[2] < mb[0] or bbox[0] > mb[2] or bbox[3] < mb[1] or bbox[1] > mb[3]:
        raise InputError(f"{dsm_paths[0]}: the DSM ({mb[0]:.0f}, {mb[1]:.0f})-({mb[2]:.0f}, {mb[3]:.0f}) does not "
                         f"overlap the box {tuple(bbox)} in {work_crs.to_string()}", Path(dsm_paths[0]))
    grid = RegionGrid.over(bbox, spacing_m)
    plan = grid.tiles(tile_cells)
    local = [Path(p) for p in [*dsm_paths, *element_paths, *([dtm_path] if dtm_path else [])] if Path(p).is_file()]
    key = run_key(ALGORITHM_VERSION, settings.model_dump(mode="json"), work_crs.to_string(), list(bbox), spacing_m,
                  tile_cells, open_ground_m, dsm_paths, *local)
    cells = sum(w[2] * w[3] for w in plan.values())

    def time_check(n_workers: int) -> None:
        task_time_check(cells, settings, element_paths, cell_m, mb, n_workers, max_hours, note,
                        f"{output}: {cells:,} cells of {spacing_m:g} m", "use a larger --spacing-m, a smaller --bbox "
                        "or a larger --step-s, or add workers (--workers, --scheduler)")

    if not scheduler:  # a LocalCluster has one worker per core: refused before anything is written
        time_check(workers or os.cpu_count() or 1)
    store = PartStore(output, key)
    todo = {k: (grid, w, dsm_paths, str(dtm_path) if dtm_path else None, work_crs.to_wkt(), settings, open_ground_m)
            for k, w in plan.items() if not store.done(k)}
    with open_client(workers, scheduler) as client:
        n_workers = len(client.scheduler_info()["workers"])
        if scheduler:
            time_check(n_workers)
        sky = sky_inputs([Path(p) for p in element_paths], settings)  # after the cluster answers
        before = worker_usage(client)
        run_tasks(client, region_task, todo, on_result=store.save, skipped=len(plan) - len(todo), progress=progress,
                  shared={"sky": sky}, cancel=cancel)
        after = worker_usage(client)
    bands = np.full((4, grid.rows, grid.cols), np.nan, np.float32)
    for k, (r0, c0, rows, cols) in plan.items():
        bands[:, r0:r0 + rows, c0:c0 + cols] = store.load(k)["bands"]
    write_cog(output, bands, grid.transform, work_crs, BANDS)
    store.remove()
    street = np.isfinite(bands[1])
    return RegionSummary(
        cols=grid.cols, rows=grid.rows, spacing_m=spacing_m, street_cells=int(street.sum()),
        street_km2=round(float(street.sum()) * spacing_m**2 / 1e6, 4),
        denied_cells=int((street & ((bands[1] < settings.availability_threshold) | (bands[3] > 0))).sum()),
        unknown_cells=int((bands[3] > 0).sum()),
        mean_availability=round(float(np.nanmean(bands[1])), 4) if street.any() else float("nan"),
        tiles=len(plan), tiles_resumed=len(plan) - len(todo), workers=n_workers,
        seconds=round(time.perf_counter() - t0, 2),
        worker_cpu_s=round(sum(after[w][0] - before.get(w, (0.0, 0.0))[0] for w in after), 2),
        peak_worker_rss_mb=round(max(v[1] for v in after.values()), 1))


def write_cog(path: Path, bands: np.ndarray, transform, crs, descriptions) -> None:
    """Write (b, rows, cols) float32 as a Cloud-Optimised GeoTIFF (deflate, internal overviews), atomically."""
    from rasterio.io import MemoryFile
    from rio_cogeo.cogeo import cog_translate
    from rio_cogeo.profiles import cog_profiles

    from geoloc_studio.fsutil import atomic_path

    b, rows, cols = bands.shape
    profile = {"driver": "GTiff", "width": cols, "height": rows, "count": b, "dtype": "float32", "crs": crs,
               "transform": transform, "nodata": np.nan}
    cog = cog_profiles.get("deflate")
    cog.update(blockxsize=256, blockysize=256, predictor=3)
    with MemoryFile() as mem, atomic_path(path) as tmp:
        with mem.open(**profile) as src:
            src.write(bands)
            for i, d in enumerate(descriptions, start=1):
                src.set_band_description(i, d)
        with mem.open() as src:
            cog_translate(src, str(tmp), cog, in_memory=True, quiet=True, overview_resampling="nearest",
                          use_cog_driver=False)
