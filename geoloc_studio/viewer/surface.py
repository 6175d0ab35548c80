"""The DSM as a decimated triangle mesh around the shown segments, ground and buildings apart."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Most grid vertices along one side: a 600 m window becomes ~3 m cells, ~130 k triangles, ~2 MB.
MAX_SIDE = 200
#: A cell standing this far above the ground counts as building (or tree, bridge...).
BUILDING_ABOVE_GROUND_M = 2.5
#: The mesh covers the shown segments' route samples buffered by this much.
PAD_M = 60.0


@dataclass
class SurfaceMesh:
    vertices: np.ndarray  # (v, 3) float32, scene-origin relative: the DSM
    bare_vertices: np.ndarray  # (v, 3) the same grid at ground height (buildings removed)
    faces: np.ndarray  # (f, 3) int32, all of them (drawn over bare_vertices)
    building: np.ndarray  # (f,) bool: faces touching a cell above the ground
    cell_m: float
    ground_source: str  # "dtm" or "dsm-p10": how cells were told apart


def window_for(route_xy_m: np.ndarray, pad_m: float = PAD_M) -> tuple[float, float, float, float]:
    """(left, bottom, right, top) around route points."""
    xy = np.asarray(route_xy_m, np.float64).reshape(-1, 2)
    return (float(xy[:, 0].min() - pad_m), float(xy[:, 1].min() - pad_m), float(xy[:, 0].max() + pad_m),
            float(xy[:, 1].max() + pad_m))


def block_max(z: np.ndarray, k: int) -> np.ndarray:
    """Highest finite value of each k x k block (NaN where a block has none): roofs survive decimation."""
    if k <= 1:
        return z.astype(np.float32)
    r, c = -(-z.shape[0] // k) * k, -(-z.shape[1] // k) * k
    pad = np.full((r, c), np.nan, np.float32)
    pad[: z.shape[0], : z.shape[1]] = z
    blocks = pad.reshape(r // k, k, c // k, k)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmax(blocks, axis=(1, 3))


def grid_mesh(z: np.ndarray, x0_m: float, y0_m: float, cell_m: float, origin_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices at cell centres of a north-up grid (row 0 at the top, ``y0_m`` its top edge) and two
    triangles per 2 x 2 block of finite cells, counter-clockwise seen from above."""
    rows, cols = z.shape
    jj, ii = np.meshgrid(np.arange(cols), np.arange(rows))
    x = x0_m + (jj + 0.5) * cell_m - origin_m[0]
    y = y0_m - (ii + 0.5) * cell_m - origin_m[1]
    verts = np.column_stack([x.ravel(), y.ravel(), (z.astype(np.float64) - origin_m[2]).ravel()]).astype(np.float32)
    if rows < 2 or cols < 2:
        return verts, np.zeros((0, 3), np.int32)
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]  # a b / c d: a top-left
    fin = np.isfinite(z)
    ok = fin[:-1, :-1] & fin[:-1, 1:] & fin[1:, :-1] & fin[1:, 1:]
    # Seen from above (+z), top-left -> bottom-left -> top-right is counter-clockwise.
    faces = np.concatenate([np.stack([a[ok], c[ok], b[ok]], 1), np.stack([b[ok], c[ok], d[ok]], 1)])
    return verts, faces.astype(np.int32)


def surface_mesh(project, bounds: tuple[float, float, float, float], origin_m: np.ndarray,
                 max_side: int = MAX_SIDE) -> SurfaceMesh:
    """The project's DSM inside ``bounds`` as a mesh of at most ``max_side`` x ``max_side`` vertices.

    Faces whose cells stand more than ``BUILDING_ABOVE_GROUND_M`` above the ground (the DTM
    when the project has one, else the window's 10th height percentile) are building faces,
    so the viewer draws them in their own colour; ``bare_vertices`` lower every cell to the ground
    to show the street without buildings. Raises GeolocError (naming the file) when the DSM cannot
    be read or has no data there.
    """
    from geoloc_studio.errors import InputError
    from geoloc_studio.terrain import open_dsm

    inputs = project.model.inputs
    if not inputs.dsm:
        raise InputError(f"{project.file}: the project has no DSM", project.file)
    with open_dsm([project.resolve(p) for p in inputs.dsm], crs=project.model.crs) as mosaic:
        win = mosaic.read(bounds)
    if not np.isfinite(win.z_m).any():
        raise InputError(f"{project.resolve(inputs.dsm[0])}: the DSM has no data around the shown segments",
                         project.resolve(inputs.dsm[0]))
    k = max(1, -(-max(win.z_m.shape) // max_side))
    z = block_max(win.z_m, k)
    cell = win.cell_m[0] * k
    ground_source = "dsm-p10"
    ground = np.full(z.shape, np.nanpercentile(z, 10), np.float32)
    if inputs.dtm:
        with open_dsm([project.resolve(inputs.dtm)], crs=project.model.crs) as dtm_mosaic:
            dtm = dtm_mosaic.read(win.bounds)
        if dtm.z_m.shape == win.z_m.shape:
            g = -block_max(-dtm.z_m, k)  # the lowest ground under a block
            ground = np.where(np.isfinite(g), g, ground)
            ground_source = "dtm"
    verts, faces = grid_mesh(z, win.transform.c, win.transform.f, cell, origin_m)
    above = (z - ground).ravel() > BUILDING_ABOVE_GROUND_M
    building = above[faces].any(axis=1) if len(faces) else np.zeros(0, bool)
    bare = verts.copy()
    bare[:, 2] = np.where(above, ground.ravel().astype(np.float64) - origin_m[2], verts[:, 2])
    return SurfaceMesh(verts, bare, faces, building, float(cell), ground_source)
