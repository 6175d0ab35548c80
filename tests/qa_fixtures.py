"""GNSS-only drives with a known fix quality along a route, written as real ROS 2 MCAP files."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from pyproj import Transformer


def write_gnss_drive(path: Path, start_xy_m: tuple[float, float], start_utc: datetime, length_m: float,
                     quality, speed_m_s: float = 10.0, rate_hz: float = 10.0, jump_at_m: float | None = None,
                     crs: str = "EPSG:27700") -> dict:
    """A drive due east along y = start_y from start_x, one NavSatFix per 1 / rate_hz.

    ``quality(chainage_m) -> (status, sigma_h_m)``; status -1 writes a no-fix message. A fix at
    ``jump_at_m`` is displaced 5 m north (a multipath jump). Returns the counts written.
    """
    from geoloc_studio.drives.write import DriveWriter

    to_wgs = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    n = int(round(length_m / speed_m_s * rate_hz)) + 1
    t0_ns = int(start_utc.timestamp() * 1e9)
    counts = {"fixes": n, "no_fix": 0, "jumps": 0}
    jumped = False
    with DriveWriter(path) as w:
        for k in range(n):
            s = k * speed_m_s / rate_hz
            status, sigma = quality(s)
            x, y = start_xy_m[0] + s, start_xy_m[1]
            if jump_at_m is not None and not jumped and s >= jump_at_m:
                y += 5.0
                jumped = True
                counts["jumps"] += 1
            stamp = t0_ns + int(round(k / rate_hz * 1e9))
            if status < 0:
                w.navsat_fix(stamp, float("nan"), float("nan"), float("nan"), -1, [0.0] * 9)
                counts["no_fix"] += 1
                continue
            lon, lat = to_wgs.transform(x, y)
            var = sigma ** 2
            w.navsat_fix(stamp, lat, lon, 60.0, status, [var, 0, 0, 0, var, 0, 0, 0, 2 * var])
    return counts


def register_drive(project, path: Path, name: str) -> None:
    from geoloc_studio.drives.project_drives import add_drive

    add_drive(project, path, name)
    project.save()



def at(hour: int, minute: int = 0, day: int = 4) -> datetime:
    return datetime(2022, 2, day, hour, minute, tzinfo=UTC)


def in_any(s: float, intervals) -> bool:
    return any(lo <= s < hi for lo, hi in intervals)


def expected_confusion(forecast, epoch_index: int, bad_samples: np.ndarray) -> dict:
    """The sample confusion computed directly from the forecast's arrays at one epoch."""
    from geoloc_studio.forecast.visibility import fix_mask

    st = forecast.settings
    denied = ~fix_mask(forecast.usable[:, epoch_index], forecast.pdop[:, epoch_index], st["min_satellites"],
                       st["max_pdop"])
    unknown = ~denied & forecast.unknown
    gnss = ~denied & ~unknown
    return {row: {"drive_bad": int((m & bad_samples).sum()), "drive_good": int((m & ~bad_samples).sum())}
            for row, m in (("forecast_denied", denied), ("forecast_unknown", unknown), ("forecast_gnss", gnss))}, denied
