"""Satellite rays at one route sample and epoch, and the horizon mask as a ring, in scene coordinates.

The forecast (``geoloc_studio.forecast``) already holds, per sample, the horizon mask (true
azimuths) and every satellite's Earth-fixed position per epoch; ``ForecastResult.sky_tracks``
turns them into azimuth/elevation and usability. Here those directions become 3-D rays from the
antenna. The scene's x/y axes are the projected CRS's grid east/north, which differ from true
east/north by the meridian convergence (up to several degrees away from a zone's centre
meridian), so true azimuths are turned into grid bearings first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RAY_LENGTH_M = 40.0
RING_RADIUS_M = 15.0


@dataclass
class SkyRays:
    chainage_m: float
    epoch_utc: np.datetime64
    antenna: np.ndarray  # (3,) float32, scene-origin relative
    names: np.ndarray  # (s,) satellites above the cut-off, selected constellations
    constellations: np.ndarray
    az_deg: np.ndarray  # true azimuth
    el_deg: np.ndarray
    usable: np.ndarray  # (s,) bool: above the horizon mask
    ends: np.ndarray  # (s, 3) float32 ray ends
    ring: np.ndarray  # (a + 1, 3) float32: the horizon mask at RING_RADIUS_M, closed
    ring_unknown: np.ndarray  # (a,) bool: azimuths the DSM did not cover
    cutoff_deg: float

    @property
    def blocked(self) -> np.ndarray:
        return ~self.usable


def direction_enu(az_deg: np.ndarray, el_deg: np.ndarray, convergence_deg: float) -> np.ndarray:
    """Unit vectors (..., 3) in grid east, grid north, up for true azimuths and elevations."""
    b = np.radians(np.asarray(az_deg, np.float64) - convergence_deg)
    e = np.radians(np.asarray(el_deg, np.float64))
    return np.stack([np.cos(e) * np.sin(b), np.cos(e) * np.cos(b), np.sin(e)], -1)


def parse_epoch(when_utc: str) -> np.datetime64:
    """``when_utc`` (ISO 8601, UTC) as a datetime64[s]; InputError when it is not one."""
    from geoloc_studio.errors import InputError

    try:
        return np.datetime64(when_utc.rstrip("Z"), "s")
    except ValueError as exc:
        raise InputError(f"epoch {when_utc!r}: not an ISO 8601 time such as 2022-02-04T08:00Z ({exc})") from None


def epoch_index(forecast, when_utc: str) -> int:
    """Index of the forecast epoch nearest ``when_utc`` (ISO 8601, UTC); InputError when it lies
    outside the forecast's window by more than half an epoch step (the nearest epoch would then
    be another time of day than the one asked for)."""
    from geoloc_studio.errors import InputError

    t = parse_epoch(when_utc)
    times = forecast.times_utc.astype("datetime64[s]")
    half_step_s = np.timedelta64(int(np.median(np.diff(times)).astype(np.int64) // 2) if len(times) > 1 else 0, "s")
    if t < times[0] - half_step_s or t > times[-1] + half_step_s:
        raise InputError(f"epoch {when_utc}: outside the forecast window {times[0]}Z .. {times[-1]}Z "
                         f"(change [forecast] start_utc / end_utc in project.toml to look at another time)")
    return int(np.argmin(np.abs(times - t)))


def sky_rays(result, chainage_m: float, epoch_index: int, origin_m: np.ndarray) -> SkyRays:
    """Rays to every satellite of the selected constellations above the cut-off at the sample
    nearest ``chainage_m`` and epoch ``epoch_index`` of the forecast ``result``."""
    from geoloc_studio.terrain import grid_convergence_deg

    i = result.sample_at(chainage_m)
    j = int(np.clip(epoch_index, 0, result.n_epochs - 1))
    az, el, usable = result.sky_tracks(i)
    az, el, usable = az[:, j], el[:, j], usable[:, j]
    cutoff = float(result.settings.get("elevation_cutoff_deg", 0.0))
    selected = np.isin(result.sat_constellation, list(result.settings.get("constellations", [])))
    keep = selected & np.isfinite(el) & (el > cutoff)
    conv = float(np.atleast_1d(grid_convergence_deg(result.crs, result.x_m[i], result.y_m[i]))[0])
    antenna = np.array([result.x_m[i], result.y_m[i], result.antenna_z_m[i]], np.float64) - origin_m
    antenna = np.nan_to_num(antenna, nan=0.0)
    ends = antenna + RAY_LENGTH_M * direction_enu(az[keep], el[keep], conv)
    mask = result.horizon_deg[i]
    ring_el = np.clip(np.nan_to_num(mask, nan=0.0), 0.0, 90.0)
    ring = antenna + RING_RADIUS_M * direction_enu(result.azimuths_deg, ring_el, conv)
    return SkyRays(
        chainage_m=float(result.chainage_m[i]), epoch_utc=result.times_utc[j], antenna=antenna.astype(np.float32),
        names=result.sat_name[keep], constellations=result.sat_constellation[keep], az_deg=az[keep], el_deg=el[keep],
        usable=usable[keep], ends=ends.astype(np.float32), ring=np.vstack([ring, ring[:1]]).astype(np.float32),
        ring_unknown=~np.isfinite(mask), cutoff_deg=cutoff)
