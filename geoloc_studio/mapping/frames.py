"""Plain inputs of the mapping stages: camera, GNSS fixes and image frames.

The stages never see the MCAP layer; ``from_drive`` adapters build these from a drive.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Camera:
    """A pinhole camera (COLMAP ``PINHOLE``: fx, fy, cx, cy in pixels)."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float

    @property
    def params(self) -> list[float]:
        return [self.fx_px, self.fy_px, self.cx_px, self.cy_px]

    def to_dict(self) -> dict:
        return {"model": "PINHOLE", **dataclasses.asdict(self)}

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        return cls(**{f.name: d[f.name] for f in dataclasses.fields(cls)})


@dataclass(frozen=True)
class GnssFix:
    """One GNSS fix in the project CRS.

    ``status`` follows NavSatStatus (-1 no fix, 0 fix, 1 SBAS, 2 GBAS/RTK); ``sigma_h_m`` and
    ``sigma_v_m`` are 1-sigma horizontal/vertical errors from the fix covariance (NaN: unknown).
    """

    stamp_s: float
    x_m: float
    y_m: float
    z_m: float
    status: int
    sigma_h_m: float = math.nan
    sigma_v_m: float = math.nan


@dataclass
class Frame:
    """One camera frame: ``data`` holds encoded bytes (JPEG/PNG) or an RGB uint8 array."""

    stamp_s: float
    data: bytes | np.ndarray

    def rgb(self) -> np.ndarray:
        """The image as an (h, w, 3) uint8 RGB array."""
        if isinstance(self.data, np.ndarray):
            return self.data
        import cv2

        bgr = cv2.imdecode(np.frombuffer(self.data, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"frame at {self.stamp_s:.3f} s: image data cannot be decoded")
        return bgr[:, :, ::-1]


def sigma_from_covariance(cov_enu_m2: np.ndarray | list[float] | None) -> tuple[float, float]:
    """Horizontal and vertical 1-sigma (m) from a NavSatFix 3x3 ENU position covariance."""
    if cov_enu_m2 is None:
        return math.nan, math.nan
    c = np.asarray(cov_enu_m2, float).reshape(3, 3)
    if not np.all(np.isfinite(c)) or (c[0, 0] <= 0 and c[1, 1] <= 0):
        return math.nan, math.nan
    return math.sqrt(max(c[0, 0] + c[1, 1], 0.0) / 2.0), math.sqrt(max(c[2, 2], 0.0))
