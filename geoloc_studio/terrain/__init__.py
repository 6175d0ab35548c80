"""DSM mosaics read by window, robust ground, horizon masks and sky-view factor."""

from geoloc_studio.terrain.dsm import DsmMosaic, DsmWindow, open_dsm, robust_ground_m
from geoloc_studio.terrain.horizon import (
    HorizonMasks,
    curvature_drop_m,
    grid_convergence_deg,
    horizon_masks,
    sky_view_factor,
    unknown_rays,
)

__all__ = [
    "DsmMosaic", "DsmWindow", "HorizonMasks", "curvature_drop_m", "grid_convergence_deg", "horizon_masks",
    "open_dsm", "robust_ground_m", "sky_view_factor", "unknown_rays",
]
