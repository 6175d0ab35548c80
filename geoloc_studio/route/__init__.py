"""Route centrelines: import from any vector format and CRS, resample into chainage samples."""

from geoloc_studio.route.route import (
    RouteLine,
    RouteSamples,
    load_project_route,
    read_route,
    resample,
    utm_crs_for,
)

__all__ = ["RouteLine", "RouteSamples", "load_project_route", "read_route", "resample", "utm_crs_for"]
