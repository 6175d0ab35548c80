"""A project drive's GNSS fixes as QA needs them: in the working CRS, placed on the route, each
judged good or bad by the stated rule (status, reported covariance, jumps)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geoloc_studio.qa.config import QaConfig


@dataclass
class DriveFixes:
    name: str
    stamp_s: np.ndarray  # (n,) time order
    x_m: np.ndarray  # nan without a position
    y_m: np.ndarray
    status: np.ndarray  # NavSatStatus: -1 no fix, 0 fix, 1 SBAS/float, 2 GBAS/RTK
    sigma_h_m: np.ndarray  # nan: no covariance reported
    chainage_m: np.ndarray  # route chainage interpolated in time between good fixes; nan outside them
    off_route_m: np.ndarray  # the fix's own distance from the route (nan without a position)
    start_utc: str | None = None

    @property
    def positioned(self) -> np.ndarray:
        return (self.status >= 0) & np.isfinite(self.x_m) & np.isfinite(self.y_m)

    def bad_reasons(self, config: QaConfig) -> dict[str, np.ndarray]:
        """Boolean masks (n,) of the three ways a fix is bad; a fix may be bad in several ways."""
        pos = self.positioned
        no_fix = ~pos
        sigma = pos & np.isfinite(self.sigma_h_m) & (self.sigma_h_m > config.bad_sigma_h_m)
        return {"no_fix": no_fix, "sigma": sigma, "jump": pos & jumps(self.stamp_s, self.x_m, self.y_m, pos, config)}

    def bad(self, config: QaConfig) -> np.ndarray:
        r = self.bad_reasons(config)
        return r["no_fix"] | r["sigma"] | r["jump"]

    def usable_reference(self, config: QaConfig) -> np.ndarray:
        """Fixes good enough to measure a relocalised pose against."""
        return (self.positioned & (self.status >= config.reference_min_status) & np.isfinite(self.sigma_h_m)
                & (self.sigma_h_m <= config.reference_max_sigma_h_m))


def jumps(stamp_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, positioned: np.ndarray, config: QaConfig,
          window: int = 11) -> np.ndarray:
    """Fixes whose step from the positioned fix before them differs by more than ``config.jump_m``
    from the step the local (median over ``window`` steps) velocity predicts; only steps of at
    most ``config.max_jump_dt_s``. A lone outlier flags two fixes: the jump away and the one back."""
    from scipy.ndimage import median_filter

    out = np.zeros(len(stamp_s), bool)
    idx = np.flatnonzero(positioned)
    if len(idx) < 3:
        return out
    t, x, y = stamp_s[idx], x_m[idx], y_m[idx]
    dt = np.diff(t)
    ok = (dt > 0) & (dt <= config.max_jump_dt_s)
    dx, dy = np.diff(x), np.diff(y)
    safe = np.where(ok, dt, 1.0)
    vx = median_filter(np.where(ok, dx / safe, 0.0), size=window, mode="nearest")
    vy = median_filter(np.where(ok, dy / safe, 0.0), size=window, mode="nearest")
    miss = np.hypot(dx - vx * dt, dy - vy * dt)
    out[idx[1:][ok & (miss > config.jump_m)]] = True
    return out


def load_drive_fixes(project, drive, route_xy_m: np.ndarray, config: QaConfig) -> DriveFixes:
    """The fixes of a project drive (``[[inputs.drives]]`` entry), from the drive scan cache.

    Every fix is put on the route in time, between the fixes this report itself calls good
    (:meth:`DriveFixes.bad` is false and the fix lies within ``config.max_off_route_m`` of the
    route), each of those at its own foot on the route; before the first and after the last of
    them (or without two of them) a fix with a position near the route is put at its own foot,
    a no-fix message is not placed. A map build places frames only between
    RTK-grade fixes (route.geometry's ``PLACE_MAX_SIGMA_H_M``); a drive without RTK (a plain
    receiver, the very drive whose fix quality is in question) would then not be placed at all,
    and a metre of fix error is small against the forecast's sample spacing.

    Raises ``InputError`` when the file is missing or unreadable.
    """
    from pyproj import Transformer

    from geoloc_studio.drives.project_drives import scan_project_drive
    from geoloc_studio.route.geometry import place_in_time, project_onto_route

    info, track, _ = scan_project_drive(project, drive)
    order = np.argsort(track.fix_stamp_ns, kind="stable")
    stamp_s = track.fix_stamp_ns[order].astype(np.float64) * 1e-9
    lat, lon = track.lat_deg[order], track.lon_deg[order]
    status = np.asarray(track.status, int)[order]
    sigma = np.asarray(track.sigma_h_m, float)[order]
    ok = (status >= 0) & np.isfinite(lat) & np.isfinite(lon)
    to_crs = Transformer.from_crs("EPSG:4326", project.model.crs, always_xy=True)
    x, y = to_crs.transform(np.where(ok, lon, 0.0), np.where(ok, lat, 0.0))
    x, y = np.where(ok, x, np.nan), np.where(ok, y, np.nan)
    match = project_onto_route(np.column_stack([np.where(ok, x, 0.0), np.where(ok, y, 0.0)]), route_xy_m)
    off_route = np.where(ok, match.distance_m, np.nan)
    fixes = DriveFixes(drive.name, stamp_s, x, y, status, sigma, np.full(len(stamp_s), np.nan), off_route,
                       info.start_utc)
    near = np.nan_to_num(off_route, nan=np.inf) <= config.max_off_route_m
    anchor = ~fixes.bad(config) & near
    own = np.where(near, match.chainage_m, np.nan)
    if anchor.sum() >= 2:
        chainage, inside, _ = place_in_time(stamp_s, stamp_s[anchor], match.chainage_m[anchor])
        fixes.chainage_m = np.where(inside, chainage, own)
    else:
        fixes.chainage_m = own
    return fixes
