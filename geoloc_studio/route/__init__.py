"""Route centrelines: import from any vector format and CRS, resample into chainage samples, and
the one route geometry (`project_onto_route`, `place_in_time`, `good_fixes`)."""

from geoloc_studio.route.geometry import RouteProjection, good_fixes, place_in_time, project_onto_route
from geoloc_studio.route.route import (
    RouteLine,
    RouteSamples,
    load_project_route,
    read_route,
    resample,
    utm_crs_for,
)

__all__ = ["RouteLine", "RouteProjection", "RouteSamples", "good_fixes", "load_project_route", "place_in_time",
           "project_onto_route", "read_route", "resample", "utm_crs_for"]
