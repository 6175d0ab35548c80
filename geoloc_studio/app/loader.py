"""What the app shows, read from a project (run in worker threads, never on the UI thread)."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

# The DSM picture never needs more pixels than a large terminal shows at full zoom-out.
OVERVIEW_MAX_PX = 800
OVERVIEW_CACHE = "app_dsm_overview.npz"


@dataclass
class Raster:
    """A north-up height grid: ``values[r, c]`` is at x = x0 + (c + .5) res, y = y0 - (r + .5) res.

    Defined here, not in drawing.py: the first full screen reads it but draws no map."""

    values: np.ndarray  # float32, nan where no data
    x0_m: float
    y0_m: float
    res_m: float
    ground_m: float = 0.0  # heights below ground + 2 m are drawn as open ground

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        h, w = self.values.shape
        return self.x0_m, self.y0_m - h * self.res_m, self.x0_m + w * self.res_m, self.y0_m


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
    # forecast.glance.ForecastGlance: what the Overview shows of the forecast (at start, before its arrays load)
    glance: object | None = None


def cached_overview(project) -> Raster:
    """The DSM overview, kept in ``PROJECT/cache`` keyed by the rasters' sizes and times."""
    import numpy as np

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
    from geoloc_studio.terrain.overview import read_height_overview

    grid = read_height_overview(dsm, dtm, OVERVIEW_MAX_PX)
    raster = Raster(grid.values, grid.x0_m, grid.y0_m, grid.res_m, grid.ground_m)
    if key is not None:
        import io

        from geoloc_studio.fsutil import atomic_write_bytes

        buf = io.BytesIO()
        np.savez(buf, key=np.array(key), values=raster.values,
                 geo=np.array([raster.x0_m, raster.y0_m, raster.res_m, raster.ground_m]))
        atomic_write_bytes(project.cache_dir / OVERVIEW_CACHE, buf.getvalue())
    return raster


def load_raster(project) -> tuple[Raster | None, list[str]]:
    """The DSM overview (only the Route tab draws it) and why it could not be read."""
    from geoloc_studio.errors import GeolocError

    try:
        return cached_overview(project), []
    except GeolocError as exc:
        return None, [str(exc)]


def glance_path(project) -> Path:
    """Where the project's forecast glance is kept."""
    from geoloc_studio.forecast.glance import GLANCE_FILE

    return project.root / "cache" / GLANCE_FILE


def glance_data(project) -> StudioData | None:
    """At start: the cached forecast's glance alone (no samples, no arrays: no numpy), if it
    was made from the project's current inputs; None when the cache must be read instead."""
    from geoloc_studio.forecast.glance import load_glance
    from geoloc_studio.forecast.inputs import inputs_hash

    glance = load_glance(glance_path(project), inputs_hash(project))
    return None if glance is None else StudioData(None, None, None, [], glance)


def glance_for(project, forecast):
    """The glance of ``forecast`` (a result of ``project``): read from beside the cache, else made
    from the arrays and written there (a cache from before glances; the next start reads it)."""
    from geoloc_studio.forecast.glance import glance_of, load_glance, save_glance

    path = glance_path(project)
    glance = load_glance(path, forecast.inputs_hash)
    if glance is None:
        glance = glance_of(forecast)
        # A read-only project: the next start reads the cache itself, as before glances.
        with contextlib.suppress(OSError):
            save_glance(path, glance)
    return glance


def load_studio_data(project, *, raster: bool = True) -> StudioData:
    """Route samples, cached forecast and (``raster``) the DSM overview; each failure is reported,
    not raised."""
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
        # Reading the route needs PROJ anyway: a CRS left for later (Project.load) is checked now,
        # and a bad one fails the open like any invalid project file.
        project.check_crs()
        try:
            from geoloc_studio.route import load_project_route

            r = load_project_route(project)
            samples = Samples(r.chainage_m, r.x_m, r.y_m)
        except GeolocError as exc:
            errors.append(str(exc))
    overview = None
    if raster:
        overview, raster_errors = load_raster(project)
        errors += raster_errors
    return StudioData(samples, overview, forecast, errors, None if forecast is None else glance_for(project, forecast))
