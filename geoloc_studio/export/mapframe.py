"""Autoware's ``map`` frame for a project in any projected CRS.

Autoware relates its metric ``map`` frame to the Earth through ``map_projector_info.yaml``.
The project's own CRS (a national grid such as EPSG:27700, a UTM zone, a state plane) is not
one of Autoware's projector types, so the export picks one Autoware can compute itself and
re-projects every coordinate into it (point by point, with PROJ):

- ``LocalCartesianUTM`` (default): UTM zone of the map origin (GeographicLib's standard zone,
  Norway/Svalbard exceptions included), minus the origin's UTM coordinates. Autoware's GNSS
  poser and Lanelet2's ``UtmProjector(origin)`` compute exactly this, so GNSS (eagleye)
  stretches and the visual (yabloc) maps meet in one frame.
- ``TransverseMercator``: a transverse Mercator centred on the origin's meridian
  (k0 = 0.9996, WGS84), minus the origin's northing: no UTM-zone edge, for routes far from a
  zone's central meridian or across zones.
- ``Local``: the project CRS minus a whole-metre origin, no projection at all. Autoware then
  has no geographic reference: GNSS localisation and lat/lon output are unavailable, so this
  is only for stacks that localise in map coordinates alone.

Heights: with a geographic projector the map's z is ellipsoidal (``vertical_datum: WGS84``):
the project's heights (the DSM's, orthometric) plus the project's ``mapping.geoid_height_m``,
which is the same offset the project applies to GNSS altitudes. With ``Local`` z is the
project's own height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from geoloc_studio.errors import GeolocError

PROJECTORS = ("LocalCartesianUTM", "TransverseMercator", "Local")
TM_SCALE = 0.9996


def utm_zone(lat_deg: float, lon_deg: float) -> int:
    """GeographicLib's ``UTMUPS::StandardZone`` (what Lanelet2's UtmProjector uses)."""
    zone = int(math.floor((lon_deg + 180.0) / 6.0)) % 60 + 1
    band = int(math.floor(lat_deg / 8.0))
    if band == 7 and zone == 31 and lon_deg >= 3.0:  # Norway: 32V is widened
        zone = 32
    elif band == 9 and 0.0 <= lon_deg < 42.0:  # Svalbard: only the odd zones 31..37
        zone = 2 * int(math.floor((lon_deg + 183.0) / 12.0)) + 1
    return zone


@dataclass(frozen=True)
class MapFrame:
    projector: str
    project_crs: str
    origin_lat_deg: float
    origin_lon_deg: float
    map_crs: str  # PROJ definition of the projection before the origin offset (the project CRS for Local)
    offset_xy_m: tuple[float, float]  # subtracted after projecting
    height_offset_m: float  # added to project heights

    @classmethod
    def for_project(cls, ctx, projector: str = "LocalCartesianUTM") -> MapFrame:
        """The map frame of the exported project: origin at the centre of the route's extent."""
        from geoloc_studio.export.wgs84 import to_lonlat

        if projector not in PROJECTORS:
            raise GeolocError(f"unknown projector {projector!r}: choose from {', '.join(PROJECTORS)}")
        xy = ctx.route_xy_m
        centre = (xy.min(axis=0) + xy.max(axis=0)) / 2.0
        lon, lat = (round(float(v), 7) for v in to_lonlat(ctx.crs, centre[None])[0])
        geoid = float(ctx.project.model.mapping.geoid_height_m)
        if projector == "Local":
            origin = tuple(float(math.floor(v)) for v in centre)
            return cls(projector, ctx.crs, lat, lon, ctx.crs, origin, 0.0)
        if abs(lat) > 84.0:
            raise GeolocError(f"the route lies at latitude {lat:.1f}: beyond UTM/transverse Mercator "
                              "(|lat| <= 84); use --projector Local")
        if projector == "LocalCartesianUTM":
            zone = utm_zone(lat, lon)
            crs = f"+proj=utm +zone={zone}{' +south' if lat < 0 else ''} +datum=WGS84 +units=m +no_defs"
        else:
            crs = f"+proj=tmerc +lat_0=0 +lon_0={lon} +k={TM_SCALE} +x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs"
        from pyproj import Transformer

        ox, oy = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(lon, lat)
        if projector == "TransverseMercator":
            ox = 0.0  # Autoware subtracts only the origin's northing (the easting is 0 on the meridian)
        return cls(projector, ctx.crs, lat, lon, crs, (float(ox), float(oy)), geoid)

    def from_project(self, xy_m: np.ndarray) -> np.ndarray:
        """(k, 2) project-CRS metres -> (k, 2) map-frame metres."""
        xy_m = np.asarray(xy_m, float)
        if self.map_crs == self.project_crs:
            return xy_m - np.asarray(self.offset_xy_m)
        from pyproj import Transformer

        from geoloc_studio.export.wgs84 import to_lonlat

        # Through WGS84 longitude/latitude, the same datum transformation as the nodes' lat/lon:
        # a direct project -> "+ellps=WGS84" pipeline would skip the datum shift (~100 m for OSGB36).
        lonlat = to_lonlat(self.project_crs, xy_m)
        x, y = Transformer.from_crs("EPSG:4326", self.map_crs, always_xy=True).transform(lonlat[:, 0], lonlat[:, 1])
        return np.column_stack([x, y]) - np.asarray(self.offset_xy_m)

    def yaml(self) -> str:
        """``map_projector_info.yaml``."""
        lines = [f"# written by geoloc-studio export from a project in {self.project_crs}",
                 f"projector_type: {self.projector}"]
        if self.projector == "Local":
            lines.append(f"# map x, y = {self.project_crs} easting, northing minus "
                         f"({self.offset_xy_m[0]:.0f}, {self.offset_xy_m[1]:.0f}); no geographic reference")
            return "\n".join(lines) + "\n"
        lines.append("vertical_datum: WGS84")
        if self.projector == "TransverseMercator":
            lines.append(f"scale_factor: {TM_SCALE}")
        lines += ["map_origin:", f"  latitude: {self.origin_lat_deg:.7f}", f"  longitude: {self.origin_lon_deg:.7f}",
                  "  altitude: 0.0"]
        return "\n".join(lines) + "\n"
