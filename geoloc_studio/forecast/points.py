"""The forecast's rules at any set of points: the unit of work of networks and regions.

A route forecast (:mod:`geoloc_studio.forecast.pipeline`) and each task of a road network or an
availability map apply the same steps to their points: ground from the DTM (else the DSM's
robust ground), antenna above it, horizon masks in the DSM window, unknown rays, satellites
behind the mask with the cut-off, DOP under the receiver's clock model, and the fix rule
(:func:`geoloc_studio.forecast.visibility.fix_mask`).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import timezone

import numpy as np

from geoloc_studio.forecast.visibility import clock_groups, dop, fix_mask, horizon_at_deg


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
    start = np.datetime64(settings.start_utc.astimezone(timezone.utc).replace(tzinfo=None), "s")
    end = np.datetime64(settings.end_utc.astimezone(timezone.utc).replace(tzinfo=None), "s")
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


def forecast_points(dsm, x_m, y_m, settings, sky: SkyInputs, ground_m=None, chunk: int = 16) -> PointForecast:
    """Availability etc. at points (``x_m``, ``y_m`` in the DSM window's CRS).

    ``dsm`` must hold every point buffered by ``settings.max_distance_m`` (rays that leave it
    early are flagged unknown). ``ground_m`` defaults to the DSM's robust ground under each point.
    """
    from pyproj import Transformer

    from geoloc_studio.satellites.azel import augmented_positions, topocentric_enu_m
    from geoloc_studio.terrain import grid_convergence_deg, horizon_masks, robust_ground_m, sky_view_factor, unknown_rays

    x = np.asarray(x_m, dtype=np.float64)
    y = np.asarray(y_m, dtype=np.float64)
    n = x.size
    ground = robust_ground_m(dsm, x, y) if ground_m is None else np.asarray(ground_m, dtype=np.float64)
    antenna_z = ground + settings.antenna_height_m
    conv = grid_convergence_deg(dsm.crs, x, y)
    masks = horizon_masks(dsm, x, y, antenna_z, settings.azimuth_step_deg, settings.max_distance_m,
                          convergence_deg=conv)
    top_m = float(np.nanmax(dsm.z_m)) if np.isfinite(dsm.z_m).any() else -np.inf
    unknown = unknown_rays(masks, antenna_z, top_m, settings.elevation_cutoff_deg).any(axis=1) | np.isnan(antenna_z)
    lon, lat = Transformer.from_crs(dsm.crs, "EPSG:4326", always_xy=True).transform(x, y)
    lon, lat = np.asarray(lon), np.asarray(lat)

    sat_const = sky.sat_constellation
    selected = np.isin(sat_const, settings.constellations)
    group = clock_groups(sat_const, settings.clock_model)
    e = sky.times_utc.size
    usable = np.zeros((n, e), np.int16)
    pdop = np.full((n, e), np.inf, np.float32)
    cutoff_sin = np.sin(np.radians(settings.elevation_cutoff_deg))
    mask = np.nan_to_num(masks.horizon_deg, nan=0.0)
    augmented = augmented_positions(sky.sat_ecef_m, np.float32)
    fill_z = float(np.nanmean(antenna_z)) if np.isfinite(antenna_z).any() else 0.0
    for start in range(0, n, chunk):
        sl = slice(start, min(n, start + chunk))
        z = np.nan_to_num(antenna_z[sl], nan=fill_z)
        unit = topocentric_enu_m(lon[sl], lat[sl], z, sky.sat_ecef_m, np.float32, augmented=augmented)
        unit /= np.sqrt(unit[0] ** 2 + unit[1] ** 2 + unit[2] ** 2)
        above = unit[2] > cutoff_sin
        idx = np.flatnonzero(above)
        east, north, up = (unit[k].reshape(-1)[idx] for k in range(3))
        az = np.degrees(np.arctan2(east, north)) % 360.0
        el = np.degrees(np.arcsin(np.clip(up, -1.0, 1.0)))
        rows = idx // (e * unit.shape[-1]) + start
        clear = el > horizon_at_deg(mask, settings.azimuth_step_deg, rows, az)
        ok = np.zeros(above.shape, dtype=bool)
        ok.reshape(-1)[idx[clear]] = True
        use = ok & selected
        usable[sl] = use.sum(axis=-1)
        pdop[sl] = dop(unit, use, group)[0]
    fix = fix_mask(usable, pdop, settings.min_satellites, settings.max_pdop)
    return PointForecast(
        availability=fix.mean(axis=1) if e else np.zeros(n),
        min_usable=usable.min(axis=1) if e else np.zeros(n, np.int16),
        mean_usable=usable.mean(axis=1).astype(np.float32) if e else np.zeros(n, np.float32),
        sky_view_factor=sky_view_factor(masks.horizon_deg),
        unknown=unknown,
        ground_m=ground,
    )
