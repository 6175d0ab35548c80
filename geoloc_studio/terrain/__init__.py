"""DSM mosaics read by window, robust ground, horizon masks, sky-view factor and the wall field."""

from geoloc_studio.terrain.dsm import (
    LOW_STEP_M,
    AntennaHeights,
    DsmMosaic,
    DsmWindow,
    antenna_heights_m,
    open_dsm,
    robust_ground_m,
)
from geoloc_studio.terrain.horizon import (
    HorizonMasks,
    curvature_drop_m,
    grid_convergence_deg,
    horizon_masks,
    sky_view_factor,
    unknown_rays,
)
from geoloc_studio.terrain.walls import WallField, wall_field

__all__ = [
    "LOW_STEP_M",
    "AntennaHeights",
    "DsmMosaic",
    "DsmWindow",
    "HorizonMasks",
    "WallField",
    "antenna_heights_m",
    "curvature_drop_m",
    "grid_convergence_deg",
    "horizon_masks",
    "open_dsm",
    "robust_ground_m",
    "sky_view_factor",
    "unknown_rays",
    "wall_field",
]
