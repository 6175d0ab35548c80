"""Satellites from TLE/3LE/OMM element sets and their vectorised azimuth/elevation."""

from geoloc_studio.satellites.azel import (
    azel_deg,
    azel_from_enu,
    enu_rotation,
    geodetic_to_ecef_m,
    satellite_ecef_m,
    skyfield_times,
    topocentric_enu_m,
)
from geoloc_studio.satellites.elements import (
    CONSTELLATIONS,
    Satellite,
    constellation_of,
    load_elements,
    stale_warnings,
    tle_checksum,
)

__all__ = [
    "CONSTELLATIONS", "Satellite", "azel_deg", "azel_from_enu", "constellation_of", "enu_rotation",
    "geodetic_to_ecef_m", "load_elements", "satellite_ecef_m", "skyfield_times", "stale_warnings", "tle_checksum",
    "topocentric_enu_m",
]
