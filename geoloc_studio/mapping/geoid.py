"""The geoid height of a drive's GNSS altitudes, measured against the DTM.

NavSatFix altitudes should be above the WGS84 ellipsoid, but receivers differ: some report
height above mean sea level (orthometric) already. Where the sky is open and the fixes are
RTK-grade, the antenna stands ``antenna_height_m`` above the bare ground, so the altitude minus
(DTM + antenna height) is the offset to take off: the geoid height for ellipsoidal altitudes
(~45.9 m in London), ~0 for orthometric ones. What a project should set as
``[mapping] geoid_height_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class GeoidEstimate:
    drive: str
    fixes: int  # open-sky RTK fixes on the DTM
    geoid_height_m: float  # median of altitude - (DTM + antenna height)
    spread_m: float  # 1.4826 x median absolute deviation
    configured_m: float

    @property
    def agrees(self) -> bool:
        return abs(self.geoid_height_m - self.configured_m) <= max(0.5, 3 * self.spread_m)

    def message(self) -> str:
        kind = ("orthometric already (heights above the geoid): the offset should be 0"
                if abs(self.geoid_height_m) < max(1.0, 3 * self.spread_m) else "ellipsoidal")
        return (f"{self.drive}: GNSS altitudes of {self.fixes} open-sky RTK fixes stand {self.geoid_height_m:.2f} m "
                f"(+-{self.spread_m:.2f}) above DTM + antenna height, so they look {kind}; "
                f"[mapping] geoid_height_m is {self.configured_m:g}")


def estimate_geoid_height(drive_path: str | Path, dtm_sample, crs: str, antenna_height_m: float,
                          configured_m: float = 0.0, drive_name: str = "", topics: dict | None = None,
                          max_sigma_h_m: float = 0.05, min_fixes: int = 10) -> GeoidEstimate | None:
    """Estimate from the RTK fixes (status 2, sigma_h <= ``max_sigma_h_m``) of a drive;
    ``dtm_sample(x, y)`` gives the ground height (NaN off the DTM). None with too few fixes."""
    from pyproj import Transformer

    from geoloc_studio.drives.reader import GnssMsg, open_drive
    from geoloc_studio.mapping.frames import sigma_from_covariance

    lon, lat, alt = [], [], []
    for msg in open_drive(Path(drive_path), topics).messages(("gnss",)):
        if not isinstance(msg, GnssMsg) or msg.status < 2 or not msg.covariance_type:
            continue
        sh, _ = sigma_from_covariance(msg.covariance_m2)
        if math.isfinite(sh) and sh <= max_sigma_h_m and math.isfinite(msg.alt_m):
            lon.append(msg.lon_deg)
            lat.append(msg.lat_deg)
            alt.append(msg.alt_m)
    if len(alt) < min_fixes:
        return None
    x, y = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(np.array(lon), np.array(lat))
    ground = np.asarray(dtm_sample(np.asarray(x), np.asarray(y)), float)
    d = np.asarray(alt) - ground - antenna_height_m
    d = d[np.isfinite(d)]
    if len(d) < min_fixes:
        return None
    med = float(np.median(d))
    return GeoidEstimate(drive_name, len(d), med, float(1.4826 * np.median(np.abs(d - med))), configured_m)


def project_geoid_estimates(project, pad_m: float = 200.0) -> list[GeoidEstimate | None]:
    """:func:`estimate_geoid_height` of every existing drive of a project with a DTM (the DTM
    read over the route's extent + ``pad_m``); None for a drive with too few RTK fixes on it."""
    from geoloc_studio.route import load_project_route
    from geoloc_studio.terrain import open_dsm

    model = project.model
    if not model.inputs.dtm:
        return []
    route = load_project_route(project)
    lo = np.min([route.x_m, route.y_m], axis=1) - pad_m
    hi = np.max([route.x_m, route.y_m], axis=1) + pad_m
    with open_dsm([project.resolve(model.inputs.dtm)], model.crs) as dtm:
        window = dtm.read((lo[0], lo[1], hi[0], hi[1]))
    out = []
    for d in model.inputs.drives:
        path = project.resolve(d.path)
        if path.is_file():
            out.append(estimate_geoid_height(path, window.sample, model.crs, model.forecast.antenna_height_m,
                                             model.mapping.geoid_height_m, d.name, d.topics or None))
    return out


def geoid_findings(project) -> list:
    """`check`'s findings on the drives' heights (``project.checks.Finding``; none without a DTM,
    which ``check_project`` already warns about)."""
    from geoloc_studio.errors import GeolocError
    from geoloc_studio.project.checks import Finding

    if not project.model.inputs.dtm:
        return []
    try:
        estimates = project_geoid_estimates(project)
    except GeolocError as exc:
        return [Finding("warning", "mapping", f"drive heights not compared with the DTM: {exc}")]
    out = []
    for est in estimates:
        if est is None:
            continue
        if est.agrees:
            out.append(Finding("ok", "mapping", est.message()))
        else:
            out.append(Finding("warning", "mapping", est.message(),
                               f"set [mapping] geoid_height_m = {est.geoid_height_m:.1f} in project.toml"))
    return out
