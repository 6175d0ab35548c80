"""What the app shows, read from a project (run in worker threads, never on the UI thread)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geoloc_studio.app.drawing import Raster

# The DSM picture never needs more pixels than a large terminal shows at full zoom-out.
OVERVIEW_MAX_PX = 800
OVERVIEW_CACHE = "app_dsm_overview.npz"


@dataclass
class Samples:
    """Route samples to draw: chainage and position (working CRS)."""

    chainage_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray


@dataclass
class StudioData:
    samples: Samples | None
    raster: Raster | None
    forecast: object | None  # ForecastResult
    errors: list[str]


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
            l, bt, r, tp = max(b.left, x0), max(b.bottom, y0), min(b.right, x1), min(b.top, y1)
            if r <= l or tp <= bt:
                continue
            c0 = int(np.floor((l - x0) / step))
            r0 = int(np.floor((y1 - tp) / step))
            tw = min(max(int(round((r - l) / step)), 1), w - c0)
            th = min(max(int(round((tp - bt) / step)), 1), h - r0)
            data = ds.read(
                1, out_shape=(th, tw), resampling=getattr(Resampling, resampling),
                window=from_bounds(l, bt, r, tp, ds.transform), masked=True,
            )
            tile = np.ma.filled(data.astype(np.float32), np.nan)
            dst = out[r0 : r0 + th, c0 : c0 + tw]
            np.copyto(dst, tile, where=np.isfinite(tile))
    return out


def read_dsm_overview(dsm_paths: list, dtm_path=None, max_px: int = OVERVIEW_MAX_PX) -> Raster:
    """The DSM tiles mosaicked onto one decimated north-up grid, as height above ground.

    Ground is the DTM when given (resampled onto the same grid), else the 5th percentile of
    the DSM.
    """
    box, res = _bounds_and_res(dsm_paths)
    step = max(res, max(box[2] - box[0], box[3] - box[1]) / max_px)
    dsm = _mosaic(dsm_paths, box, step, "average")
    if dtm_path is not None:
        _bounds_and_res([dtm_path])
        dtm = _mosaic([dtm_path], box, step, "average")
        ground = np.where(np.isfinite(dtm), dtm, np.nanpercentile(dsm, 5) if np.isfinite(dsm).any() else 0.0)
        return Raster(dsm - ground, box[0], box[3], step, 0.0)
    finite = dsm[np.isfinite(dsm)]
    return Raster(dsm, box[0], box[3], step, float(np.percentile(finite, 5)) if finite.size else 0.0)


def cached_overview(project) -> Raster:
    """The DSM overview, kept in ``PROJECT/cache`` keyed by the rasters' sizes and times."""
    dsm = [project.resolve(p) for p in project.model.inputs.dsm]
    dtm = project.resolve(project.model.inputs.dtm) if project.model.inputs.dtm else None
    files = dsm + ([dtm] if dtm else [])
    try:
        key = repr([(str(p), p.stat().st_size, p.stat().st_mtime_ns) for p in files] + [OVERVIEW_MAX_PX])
    except OSError:
        key = None  # a missing raster is reported by the read below
    path = project.root / "cache" / OVERVIEW_CACHE
    if key is not None and path.exists():
        try:
            with np.load(path, allow_pickle=False) as z:
                if str(z["key"]) == key:
                    x0, y0, res, ground = (float(v) for v in z["geo"])
                    return Raster(z["values"], x0, y0, res, ground)
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache is rebuilt
    raster = read_dsm_overview(dsm, dtm)
    if key is not None:
        import io

        from geoloc_studio.fsutil import atomic_write_bytes

        buf = io.BytesIO()
        np.savez(buf, key=np.array(key), values=raster.values,
                 geo=np.array([raster.x0_m, raster.y0_m, raster.res_m, raster.ground_m]))
        atomic_write_bytes(project.cache_dir / OVERVIEW_CACHE, buf.getvalue())
    return raster


def load_studio_data(project) -> StudioData:
    """Route samples, DSM overview and cached forecast; each failure is reported, not raised."""
    from geoloc_studio.errors import GeolocError

    errors: list[str] = []
    forecast = None
    try:
        from geoloc_studio.forecast import load_cached

        forecast = load_cached(project)
    except ImportError:
        pass
    except GeolocError as exc:
        errors.append(f"cached forecast: {exc}")
    samples = None
    if forecast is not None:
        samples = Samples(forecast.chainage_m, forecast.x_m, forecast.y_m)
    else:
        try:
            from geoloc_studio.route import load_project_route

            r = load_project_route(project)
            samples = Samples(r.chainage_m, r.x_m, r.y_m)
        except GeolocError as exc:
            errors.append(str(exc))
    raster = None
    try:
        raster = cached_overview(project)
    except GeolocError as exc:
        errors.append(str(exc))
    return StudioData(samples, raster, forecast, errors)
