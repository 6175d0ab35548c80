"""Building walls from a DSM: the signed horizontal distance to the nearest wall, per height.

A point seen on a facade at height ``z`` above the ground lies on the outline of the cells
whose surface stands higher than ``z``. So the field is built per height level: for each
level, the cells of the DSM more than that level above the ground are "building", and the
signed distance to their outline (positive outside, in the street) is tabulated on a grid
finer than the DSM's. Levels matter for along-street position: where two buildings of
different heights stand side by side, the taller one's side wall above the lower roof runs
across the street, and so do the building ends at every side street.

A DSM rasterised by cell centres (GDAL's rule, and what a LiDAR first-return grid
approximates) knows a wall only to its edge cell: the outline is taken halfway between the
cell centres on either side (the 0.5 level of the bilinearly interpolated building mask),
so a wall is found up to half a cell off, but without bias: over the walls a drive sees the
errors average out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rasterio.transform import Affine

from geoloc_studio.terrain.dsm import DsmWindow

DEFAULT_LEVELS_M = (2.5, 5.0, 8.0, 12.0, 16.0, 21.0, 27.0, 34.0, 42.0, 52.0, 64.0)
# Distances are kept to +- this, in float16 (a millimetre near the walls, where they are used):
# the 11 levels of a 2 x 2 km window at 0.5 m take 350 MB instead of 700 MB.
CLIP_M = 16.0


@dataclass
class WallField:
    """Signed distance to building walls, one grid per height level (above the ground)."""

    levels_m: np.ndarray  # (L,) ascending heights above the ground
    sdf_m: np.ndarray  # (L, rows, cols) float16: + outside buildings, - inside, within +-CLIP_M; nan unknown
    transform: Affine  # of the fine grid (north-up)

    @property
    def cell_m(self) -> float:
        return abs(self.transform.a)

    def level_index(self, height_above_ground_m: np.ndarray) -> np.ndarray:
        """Index of the highest level at or below each height; -1 below the first level."""
        return np.searchsorted(self.levels_m, np.asarray(height_above_ground_m, float), side="right") - 1

    def sample(self, x_m, y_m, level: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (n,) and its horizontal gradient (n, 2) at points on their levels
        (bilinear; nan outside the grid, on unknown cells or for level -1)."""
        x, y = np.asarray(x_m, float), np.asarray(y_m, float)
        lev = np.asarray(level)
        col = (x - self.transform.c) / self.transform.a - 0.5
        row = (y - self.transform.f) / self.transform.e - 0.5
        _, rows, cols = self.sdf_m.shape
        r0, c0 = np.floor(row).astype(np.int64), np.floor(col).astype(np.int64)
        ok = (lev >= 0) & (r0 >= 0) & (c0 >= 0) & (r0 < rows - 1) & (c0 < cols - 1)
        d = np.full(len(x), np.nan)
        grad = np.full((len(x), 2), np.nan)
        if not ok.any():
            return d, grad
        L, r, c = lev[ok], r0[ok], c0[ok]
        fr, fc = row[ok] - r, col[ok] - c
        z00 = self.sdf_m[L, r, c].astype(np.float64)
        z01 = self.sdf_m[L, r, c + 1].astype(np.float64)
        z10 = self.sdf_m[L, r + 1, c].astype(np.float64)
        z11 = self.sdf_m[L, r + 1, c + 1].astype(np.float64)
        d[ok] = (z00 * (1 - fr) * (1 - fc) + z01 * (1 - fr) * fc + z10 * fr * (1 - fc) + z11 * fr * fc)
        d_dc = ((z01 - z00) * (1 - fr) + (z11 - z10) * fr) / self.transform.a
        d_dr = ((z10 - z00) * (1 - fc) + (z11 - z01) * fc) / self.transform.e
        grad[ok, 0], grad[ok, 1] = d_dc, d_dr
        return d, grad


def wall_field(dsm: DsmWindow, ground: DsmWindow | np.ndarray, levels_m=DEFAULT_LEVELS_M,
               upsample: int = 2, max_bytes: int = 1 << 30) -> WallField:
    """The :class:`WallField` of ``dsm`` over ``ground`` (a DTM window on the same grid, or an
    array of ground heights of the DSM's shape), on a grid ``upsample`` times finer (less, down
    to the DSM's own grid, if the field would take more than ``max_bytes``)."""
    from scipy import ndimage

    g = ground.z_m if isinstance(ground, DsmWindow) else np.asarray(ground)
    if g.shape != dsm.z_m.shape:
        raise ValueError(f"ground grid {g.shape} does not match the DSM window {dsm.z_m.shape}")
    hag = dsm.z_m.astype(np.float64) - g
    known = np.isfinite(hag)
    rows, cols = hag.shape
    levels = np.asarray(sorted(levels_m), float)
    while upsample > 1 and 2 * len(levels) * rows * cols * upsample ** 2 > max_bytes:
        upsample -= 1
    fine = float(dsm.cell_m[0]) / upsample
    # fine cell centres in coarse pixel coordinates, where coarse centres sit at i + 0.5
    fr = (np.arange(rows * upsample) + 0.5) / upsample - 0.5
    fc = (np.arange(cols * upsample) + 0.5) / upsample - 0.5
    grid = np.meshgrid(fr, fc, indexing="ij")
    known_f = ndimage.map_coordinates(known.astype(np.float32), grid, order=1, mode="nearest") > 0.999
    sdf = np.empty((len(levels), rows * upsample, cols * upsample), np.float16)
    for i, level in enumerate(levels):
        mask = np.where(known, hag > level, False).astype(np.float32)
        inside = ndimage.map_coordinates(mask, grid, order=1, mode="nearest") >= 0.5
        if not inside.any():  # no building this high: every point is far from any wall
            sdf[i] = np.where(known_f, CLIP_M, np.nan)
            continue
        # distances between fine cell centres; the wall lies half a fine cell from either side
        out_d = ndimage.distance_transform_edt(~inside, sampling=fine) - 0.5 * fine
        in_d = ndimage.distance_transform_edt(inside, sampling=fine) - 0.5 * fine
        s = np.clip(np.where(inside, -in_d, out_d), -CLIP_M, CLIP_M)
        s[~known_f] = np.nan
        sdf[i] = s
    t = dsm.transform
    transform = Affine(t.a / upsample, t.b, t.c, t.d, t.e / upsample, t.f)
    return WallField(levels, sdf, transform)
