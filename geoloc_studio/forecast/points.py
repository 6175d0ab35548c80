"""The forecast's rules at any set of points: the unit of work of networks and regions.

A route forecast (:mod:`geoloc_studio.forecast.pipeline`) and each task of a road network or an
availability map apply the same steps to their points: ground from the DTM (else the DSM's
robust ground), antenna above it, horizon masks in the DSM window, unknown rays, the visibility
loop (:func:`geoloc_studio.forecast.visibility.visible_and_dop`: satellites behind the mask
above the cut-off, DOP under the receiver's clock model) and the fix rule
(:func:`geoloc_studio.forecast.visibility.fix_mask`).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, replace
from datetime import UTC

import numpy as np

from geoloc_studio.forecast.shared_sky import DIRECTION_CELL_M, group_points, shared_sky, usable_and_pdop
from geoloc_studio.forecast.visibility import clock_groups, fix_mask, visible_and_dop


@dataclass
class SkyInputs:
    """Satellite positions shared by every task of a run (computed once, shipped once)."""

    times_utc: np.ndarray  # (e,) datetime64[s]
    sat_ecef_m: np.ndarray  # (e, s, 3)
    sat_constellation: np.ndarray  # (s,) str


@dataclass
class PointForecast:
    availability: np.ndarray  # (n,) share of epochs with a fix
    min_usable: np.ndarray  # (n,) int16
    mean_usable: np.ndarray  # (n,) float32
    sky_view_factor: np.ndarray  # (n,)
    unknown: np.ndarray  # (n,) bool: rays leave the DSM where an obstruction could matter
    ground_m: np.ndarray  # (n,)


def epochs(settings) -> np.ndarray:
    """The forecast epochs of ``settings`` (start to end inclusive at ``step_s``), datetime64[s]."""
    start = np.datetime64(settings.start_utc.astimezone(UTC).replace(tzinfo=None), "s")
    end = np.datetime64(settings.end_utc.astimezone(UTC).replace(tzinfo=None), "s")
    step = np.timedelta64(int(settings.step_s), "s")
    times = np.arange(start, end + step, step)
    return times[times <= end]


def sky_inputs(element_paths, settings) -> SkyInputs:
    """Satellite ECEF positions at the forecast epochs from element-set files (strict)."""
    from geoloc_studio.errors import InputError
    from geoloc_studio.satellites import load_elements, satellite_ecef_m

    sats, _ = load_elements(element_paths, strict=True)
    times = epochs(settings)
    const = np.array([s.constellation for s in sats])
    if not np.isin(const, settings.constellations).any():
        raise InputError(f"{element_paths[0]}: no satellites of the selected constellations "
                         f"{settings.constellations} in the element sets", element_paths[0])
    return SkyInputs(times, satellite_ecef_m(sats, times), const)


def task_time_check(n_samples: int, settings, element_paths, cell_m: float, dsm_bounds, workers: int,
                    max_hours: float | None, note, what: str, hint: str) -> None:
    """Refuse a tiled forecast of ``n_samples`` points on ``workers`` estimated above ``max_hours``
    (see :mod:`geoloc_studio.budget`)."""
    from geoloc_studio.budget import DEFAULT_MAX_HOURS, ray_cells, require_time, task_forecast_work
    from geoloc_studio.satellites import load_elements

    sats, _ = load_elements(element_paths, strict=True)
    work = task_forecast_work(n_samples, 360.0 / settings.azimuth_step_deg,
                              ray_cells(settings.max_distance_m, cell_m, dsm_bounds), epochs(settings).size, len(sats),
                              workers)
    require_time(work, what, hint, DEFAULT_MAX_HOURS if max_hours is None else max_hours, note=note)


_made = threading.local()


def _to_wgs84(crs):
    """The transformer from ``crs`` to WGS84 lon/lat, made once per thread: making one costs ~26 ms,
    a task's transform of its samples under 1 ms (a worker runs many tasks in one CRS)."""
    from pyproj import CRS, Transformer

    cache = _made.__dict__.setdefault("to_wgs84", {})
    key = CRS.from_user_input(crs).to_wkt()
    if key not in cache:
        cache[key] = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    return cache[key]


def forecast_points(dsm, x_m, y_m, settings, sky: SkyInputs, ground_m=None, chunk: int = 16,
                    direction_cell_m: float | None = DIRECTION_CELL_M, cpu_s: dict | None = None,
                    shortcuts: bool = True) -> PointForecast:
    """Availability etc. at points (``x_m``, ``y_m`` in the DSM window's CRS).

    ``dsm`` must hold every point buffered by ``settings.max_distance_m`` (rays that leave it
    early are flagged unknown). ``ground_m`` defaults to the DSM's robust ground under each point.
    Satellite directions are shared by the points of each ``direction_cell_m`` square
    (:mod:`geoloc_studio.forecast.shared_sky`); ``None`` computes them from every point, as the
    route forecast does (~100x the CPU time of the visibility step). ``cpu_s``, if given, gets the
    CPU seconds of each step added under ``ground``, ``horizon``, ``directions`` and ``visibility``.
    ``shortcuts`` (same results, ``tests/test_scale_shortcuts.py``): points given more than once
    are computed once, and negative horizons are traced only where the masks use them
    (``needed_above_deg`` of :func:`~geoloc_studio.terrain.horizon_masks`); ``False`` is the
    engine without them, the benchmark's reference.
    """
    import time

    lap = [time.process_time()]

    def spent(step: str) -> None:
        now = time.process_time()
        if cpu_s is not None:
            cpu_s[step] = cpu_s.get(step, 0.0) + now - lap[0]
        lap[0] = now

    from geoloc_studio.terrain import (
        antenna_heights_m,
        grid_convergence_deg,
        horizon_masks,
        robust_ground_m,
        sky_view_factor,
        unknown_rays,
    )

    x = np.asarray(x_m, dtype=np.float64)
    y = np.asarray(y_m, dtype=np.float64)
    n = x.size
    ground = robust_ground_m(dsm, x, y) if ground_m is None else np.asarray(ground_m, dtype=np.float64)
    antenna_z = antenna_heights_m(dsm, x, y, ground, settings.antenna_height_m).z_m
    conv = grid_convergence_deg(dsm.crs, x, y)
    # A junction is the end of every edge meeting there: its horizon and sky are computed once.
    if shortcuts:
        _, first, inverse = np.unique(np.column_stack([x, y, antenna_z]), axis=0, return_index=True,
                                      return_inverse=True)
        inverse = inverse.reshape(-1)
    else:
        first = inverse = np.arange(n)
    spent("ground")
    # Horizons at or below the cut-off (>= 0 in the settings) matter only as horizon_masks'
    # needed_above_deg says.
    needed = settings.elevation_cutoff_deg if shortcuts else None
    unique_masks = horizon_masks(dsm, x[first], y[first], antenna_z[first], settings.azimuth_step_deg,
                                 settings.max_distance_m, convergence_deg=conv[first], needed_above_deg=needed)
    masks = replace(unique_masks, horizon_deg=unique_masks.horizon_deg[inverse],
                    covered_m=unique_masks.covered_m[inverse], convergence_deg=conv)
    top_m = float(np.nanmax(dsm.z_m)) if np.isfinite(dsm.z_m).any() else -np.inf
    unknown = unknown_rays(masks, antenna_z, top_m, settings.elevation_cutoff_deg).any(axis=1) | np.isnan(antenna_z)
    lon, lat = _to_wgs84(dsm.crs).transform(x, y)
    lon, lat = np.asarray(lon), np.asarray(lat)
    spent("horizon")

    const = sky.sat_constellation
    present = list(dict.fromkeys(const.tolist()))
    selected = np.isin(const, settings.constellations)
    if direction_cell_m is None:
        vis = visible_and_dop(lon, lat, antenna_z, sky.sat_ecef_m, const, selected, present,
                              np.nan_to_num(masks.horizon_deg, nan=0.0), settings.azimuth_step_deg,
                              settings.elevation_cutoff_deg, chunk=chunk, clock_model=settings.clock_model)
        usable, pdop = vis.usable, vis.pdop
    else:
        clock = clock_groups(const, settings.clock_model)
        group = group_points(x, y, direction_cell_m)
        shared = shared_sky(lon, lat, antenna_z, group, sky.sat_ecef_m, selected, clock, settings.azimuth_step_deg,
                            settings.elevation_cutoff_deg)
        spent("directions")
        usable, pdop = usable_and_pdop(unique_masks.horizon_deg, group[first], shared,
                                       int(clock.max()) + 1 if clock.size else 1)
        usable, pdop = usable[inverse], pdop[inverse]
    e = sky.times_utc.size
    fix = fix_mask(usable, pdop, settings.min_satellites, settings.max_pdop)
    out = PointForecast(
        availability=fix.mean(axis=1) if e else np.zeros(n),
        min_usable=usable.min(axis=1) if e else np.zeros(n, np.int16),
        mean_usable=usable.mean(axis=1).astype(np.float32) if e else np.zeros(n, np.float32),
        sky_view_factor=sky_view_factor(masks.horizon_deg),
        unknown=unknown,
        ground_m=ground,
    )
    spent("visibility")
    return out
