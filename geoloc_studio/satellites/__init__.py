"""Satellites from TLE/3LE/OMM element sets, their vectorised azimuth/elevation and GLONASS slots.

The element-set names load on first use (they bring sgp4 and its OMM reader, ~60 ms): the app
labels a cached forecast's GLONASS satellites through ``glonass`` and ``azel`` (numpy only)
while it starts.
"""

from geoloc_studio.satellites.azel import (
    azel_deg,
    azel_from_enu,
    enu_rotation,
    geodetic_to_ecef_m,
    satellite_ecef_m,
    skyfield_times,
    topocentric_enu_m,
)
from geoloc_studio.satellites.glonass import (
    GlonassSlots,
    fit_slots,
    glonass_slots,
    nominal_slots_deg,
    slot_label,
    slots_from_positions,
    vehicle_number,
)

__all__ = [
    "CONSTELLATIONS",
    "GlonassSlots",
    "Satellite",
    "azel_deg",
    "azel_from_enu",
    "constellation_of",
    "enu_rotation",
    "epoch_problems",
    "fit_slots",
    "geodetic_to_ecef_m",
    "glonass_slots",
    "load_elements",
    "nominal_slots_deg",
    "satellite_ecef_m",
    "skyfield_times",
    "slot_label",
    "slots_from_positions",
    "stale_warnings",
    "tle_checksum",
    "topocentric_enu_m",
    "vehicle_number",
]

_ELEMENTS = ("CONSTELLATIONS", "Satellite", "constellation_of", "epoch_problems", "load_elements",
             "stale_warnings", "tle_checksum")


def __getattr__(name: str):
    if name in _ELEMENTS:
        from geoloc_studio.satellites import elements

        return getattr(elements, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
