"""Vectorised azimuth/elevation: satellite positions once per epoch, every observer's own frame."""

from __future__ import annotations

from functools import cache

import numpy as np

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


def geodetic_to_ecef_m(lon_deg, lat_deg, height_m) -> np.ndarray:
    """WGS84 geodetic (degrees, ellipsoidal height in metres) to ECEF metres, shape (..., 3)."""
    lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    h = np.asarray(height_m, dtype=np.float64)
    sp, cp = np.sin(lat), np.cos(lat)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * sp * sp)
    return np.stack(
        np.broadcast_arrays((n + h) * cp * np.cos(lon), (n + h) * cp * np.sin(lon), (n * (1.0 - WGS84_E2) + h) * sp),
        axis=-1,
    )


@cache
def timescale():
    """Skyfield's timescale from its built-in tables (never downloads)."""
    from skyfield.api import load

    return load.timescale(builtin=True)


def skyfield_times(times_utc: np.ndarray):
    """Skyfield ``Time`` array for UTC ``datetime64`` values (leap seconds handled per date)."""
    t = np.asarray(times_utc, dtype="datetime64[s]")
    days = t.astype("datetime64[D]")
    years = days.astype("datetime64[Y]")
    months = days.astype("datetime64[M]")
    sec = (t - days).astype(np.int64)
    return timescale().utc(
        years.astype(np.int64) + 1970,
        (months - years).astype(np.int64) + 1,
        (days - months).astype(np.int64) + 1,
        sec // 3600,
        (sec // 60) % 60,
        (sec % 60).astype(np.float64),
    )


def satellite_ecef_m(satellites, times_utc: np.ndarray) -> np.ndarray:
    """ITRS (Earth-fixed) positions of every satellite at every epoch, (e, s, 3) metres.

    One SGP4 call over all satellites and epochs (``SatrecArray``), then one TEME -> ITRS
    rotation per epoch: exactly the frames Skyfield's ``EarthSatellite.at()`` chains.
    Satellites whose propagation fails at an epoch get nan there.
    """
    from sgp4.api import SatrecArray
    from skyfield.framelib import itrs
    from skyfield.sgp4lib import TEME

    t = skyfield_times(times_utc)
    e = len(t.tt) if np.ndim(t.tt) else 1
    if not satellites:
        return np.zeros((e, 0, 3))
    whole = np.atleast_1d(t.whole)
    fraction = np.atleast_1d(t.tai_fraction - t._leap_seconds() / 86400.0)
    err, r_km, _ = SatrecArray([s.satrec for s in satellites]).sgp4(whole, fraction)
    r_km = np.where(err[..., None] == 0, r_km, np.nan)
    # rotation_at gives frame <- GCRS matrices shaped (3, 3, e).
    gcrs_from_teme = np.moveaxis(TEME.rotation_at(t), -1, 0).swapaxes(1, 2).reshape(e, 3, 3)
    itrs_from_gcrs = np.moveaxis(itrs.rotation_at(t), -1, 0).reshape(e, 3, 3)
    itrs_from_teme = itrs_from_gcrs @ gcrs_from_teme
    return np.einsum("eij,sej->esi", itrs_from_teme, r_km) * 1000.0


def enu_rotation(lon_deg, lat_deg) -> np.ndarray:
    """(..., 3, 3) matrices whose rows are the local east, north, up unit vectors in ECEF."""
    lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    sl, cl, sp, cp = np.sin(lon), np.cos(lon), np.sin(lat), np.cos(lat)
    zero = np.zeros_like(sl)
    return np.stack(
        [np.stack([-sl, cl, zero], -1), np.stack([-sp * cl, -sp * sl, cp], -1), np.stack([cp * cl, cp * sl, sp], -1)],
        axis=-2,
    )


def augmented_positions(sat_ecef_m: np.ndarray, dtype=np.float64) -> np.ndarray:
    """(4, e*s) rows X, Y, Z, 1 of every satellite and epoch, for :func:`topocentric_enu_m`.

    Made once per forecast: rebuilding this transposed copy for every chunk of observers cost
    as much as the rotations themselves.
    """
    e, s, _ = sat_ecef_m.shape
    out = np.ones((4, e * s), dtype=dtype)
    out[:3] = sat_ecef_m.reshape(e * s, 3).T
    return out


def topocentric_enu_m(lon_deg, lat_deg, height_m, sat_ecef_m: np.ndarray, dtype=np.float64,
                      augmented: np.ndarray | None = None) -> np.ndarray:
    """East, north, up offsets of every satellite from every observer, (3, n, e, s) metres.

    ``lon_deg, lat_deg, height_m`` (n,) are WGS84 geodetic observer positions (ellipsoidal
    height); ``sat_ecef_m`` (e, s, 3) comes from :func:`satellite_ecef_m`. ``float32`` halves
    the cost and still resolves directions to ~1e-5 deg (3 m at GNSS range). Pass
    ``augmented = augmented_positions(sat_ecef_m, dtype)`` when calling for many chunks.
    """
    lon = np.atleast_1d(lon_deg)
    lat = np.atleast_1d(lat_deg)
    obs = geodetic_to_ecef_m(lon, lat, np.broadcast_to(height_m, lon.shape))  # (n, 3)
    rot = enu_rotation(lon, lat)  # (n, 3, 3)
    n, (e, s, _) = len(lon), sat_ecef_m.shape
    sat = augmented_positions(sat_ecef_m, dtype) if augmented is None else augmented
    # ENU = R sat - R obs as one product [R | -R obs] @ [sat; 1], built component by component
    # so that the result is contiguous in (3, n, e, s) and the reductions over satellites run
    # on contiguous memory.
    m = np.concatenate([rot, -np.einsum("nij,nj->ni", rot, obs)[:, :, None]], axis=2).astype(dtype)  # (n, 3, 4)
    out = np.empty((3, n, e * s), dtype=dtype)
    for k in range(3):
        np.matmul(m[:, k, :], sat, out=out[k])
    return out.reshape(3, n, e, s)


def azel_from_enu(enu_m: np.ndarray, out: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (clockwise from true north) and elevation in degrees from (3, ...) ENU offsets.

    ``out``: optional (azimuth, elevation) arrays to write into.
    """
    east, north, up = enu_m[0], enu_m[1], enu_m[2]
    az, el = out if out is not None else (np.empty(east.shape, east.dtype), np.empty(east.shape, east.dtype))
    # No np.hypot, no % 360, no masked add: each cost more than the SIMD arctan2 itself.
    # GNSS ranges cannot overflow the squares; azimuth = pi - atan2(e, -n) lies in [0, 2 pi)
    # (2 pi only for e = -0.0 exactly).
    tmp = np.square(north)
    horizontal = np.square(east)
    horizontal += tmp
    np.sqrt(horizontal, out=horizontal)
    np.arctan2(up, horizontal, out=el)
    el *= 180.0 / np.pi
    np.negative(north, out=tmp)
    np.arctan2(east, tmp, out=az)
    az *= -180.0 / np.pi
    az += 180.0
    return az, el


def azel_deg(lon_deg, lat_deg, height_m, sat_ecef_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (clockwise from true north) and elevation in degrees, each (n, s, e).

    Geometric directions, no refraction: what Skyfield's
    ``(sat - wgs84.latlon(lat, lon, elevation_m=h)).at(t).altaz()`` gives.
    """
    lon = np.atleast_1d(np.asarray(lon_deg, dtype=np.float64))
    lat = np.atleast_1d(np.asarray(lat_deg, dtype=np.float64))
    h = np.broadcast_to(np.asarray(height_m, dtype=np.float64), lon.shape)
    n, (e, s, _) = lon.size, sat_ecef_m.shape
    az = np.empty((n, e, s))
    el = np.empty((n, e, s))
    sat = augmented_positions(sat_ecef_m)
    # A few observers at a time keep the ENU arrays in cache (~1 MB each): several times
    # faster on the 622-sample route than one big pass.
    chunk = max(1, 150_000 // max(1, e * s))
    for start in range(0, n, chunk):
        sl = slice(start, min(n, start + chunk))
        enu = topocentric_enu_m(lon[sl], lat[sl], h[sl], sat_ecef_m, augmented=sat)
        azel_from_enu(enu, out=(az[sl], el[sl]))
    return az.transpose(0, 2, 1), el.transpose(0, 2, 1)
