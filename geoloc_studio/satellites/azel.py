"""Vectorised azimuth/elevation: satellite positions once per epoch, every observer's own frame."""

from __future__ import annotations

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
