"""Ray-cast street images of a city of extruded buildings, for sample drives and tests.

A :class:`StreetScene` holds extruded building footprints, a ground surface, an optional
route (which gets a carriageway with markings, kerbs and pavements) and parked vehicles,
all as triangle meshes in an open3d ``RaycastingScene`` (Embree, CPU). Each pixel's ray is
cast exactly; its colour comes from deterministic procedural textures evaluated at the hit
point's *world* coordinates on the hit face (brick courses, window grids with varied
frames, shop signs with glyphs, goods in shop windows, grime and stains at several scales,
paving slabs, asphalt grain and aggregate, road markings, kerbs). The same wall therefore
looks the same from every drive and every viewpoint, which is what structure from motion
and relocalisation across drives need. Fine texture fades out where it would fall below
the pixel footprint, so distant walls do not alias into noise that changes every frame.

Conventions
-----------
World: the buildings' CRS (EPSG:27700 for the samples): x east, y north, z up, metres.
Camera: OpenCV — x right, y down, z forward (optical axis). ``cam_from_world`` is the 4x4
matrix ``T`` with ``X_cam = T[:3,:3] @ X_world + T[:3,3]`` (COLMAP's convention too).
Yaw is the heading of the optical axis, clockwise from grid north (+y), in degrees;
pitch is positive looking up. Pixel centres are at integer + 0.5 (COLMAP convention).

Usage::

    from geoloc_samples.city import load_buildings
    from geoloc_samples.render import StreetScene, Lighting, pinhole_K, cam_from_world, box_street_buildings

    buildings, route_xy = box_street_buildings(seed=1)   # or load_buildings(path)
    scene = StreetScene.from_buildings(buildings, ground=0.0, route_xy=route_xy, seed=1)
    K = pinhole_K()                                       # fx=fy=525, cx=320, cy=240
    T = cam_from_world(position_m=(x, y, 1.6), yaw_deg=0.0)
    rgb = scene.render(T, K, width=640, height=480, lighting=Lighting.morning())  # uint8 HxWx3

``scene.render(position_m=..., yaw_deg=..., K=K)`` builds ``T`` itself; ``ground`` may also
be ``(dtm_array, affine_transform)``. ``python -m geoloc_samples.render OUT_DIR``
renders a few demo frames and prints timings and SIFT counts.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geoloc_samples.city import Building
from geoloc_studio.errors import InputError

# ----------------------------------------------------------------------------- geometry


@dataclass(frozen=True)
class Vehicle:
    """A parked vehicle box: centre on the ground, yaw clockwise from grid north."""

    x_m: float
    y_m: float
    yaw_deg: float
    length_m: float = 4.4
    width_m: float = 1.8
    height_m: float = 1.5
    colour: tuple[float, float, float] = (0.6, 0.1, 0.1)
    id: int = 0


def pinhole_K(fx: float = 525.0, fy: float = 525.0, cx: float = 320.0, cy: float = 240.0) -> np.ndarray:
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def cam_from_world(position_m: Sequence[float], yaw_deg: float, pitch_deg: float = 0.0,
                   roll_deg: float = 0.0) -> np.ndarray:
    """4x4 ``cam_from_world`` for a camera at ``position_m`` looking along ``yaw_deg``."""
    yaw, pitch, roll = map(math.radians, (yaw_deg, pitch_deg, roll_deg))
    fwd = np.array([math.sin(yaw) * math.cos(pitch), math.cos(yaw) * math.cos(pitch), math.sin(pitch)])
    right = np.array([math.cos(yaw), -math.sin(yaw), 0.0])
    down = np.cross(fwd, right)
    if roll:
        c, s = math.cos(roll), math.sin(roll)
        right, down = c * right + s * down, -s * right + c * down
    R = np.stack([right, down, fwd])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ np.asarray(position_m, dtype=float)
    return T


def box_street_buildings(seed: int = 0, length_m: float = 240.0, street_half_width_m: float = 9.0,
                         curve_radius_m: float | None = None) -> tuple[list[Building], np.ndarray]:
    """A small test city: a street (straight north, or an arc of ``curve_radius_m``) lined by boxes.

    Returns the buildings and the street centreline (n, 2), starting at the origin (0, 0).
    """
    import shapely.geometry

    rng = np.random.default_rng(seed)
    s = np.arange(0.0, length_m + 0.1, 2.0)
    if curve_radius_m:
        ang = s / curve_radius_m
        centre = np.stack([curve_radius_m * (1 - np.cos(ang)), curve_radius_m * np.sin(ang)], axis=1)
        tang = np.stack([np.sin(ang), np.cos(ang)], axis=1)
    else:
        centre = np.stack([np.zeros_like(s), s], axis=1)
        tang = np.tile([0.0, 1.0], (len(s), 1))
    normal = np.stack([tang[:, 1], -tang[:, 0]], axis=1)  # to the right of travel
    out: list[Building] = []
    for side in (-1.0, 1.0):
        pos = -10.0
        while pos < length_m + 10.0:
            w = rng.uniform(8.0, 22.0)
            depth = rng.uniform(10.0, 18.0)
            setback = rng.uniform(0.0, 1.5)
            a, b = pos, pos + w
            sa = np.linspace(a, b, max(2, int(w / 2.0) + 1))
            sa_c = np.clip(sa, 0.0, length_m)
            idx = np.clip(np.searchsorted(s, sa_c), 0, len(s) - 1)
            base = centre[idx] + tang[idx] * (sa - sa_c)[:, None]
            near = base + normal[idx] * side * (street_half_width_m + setback)
            far = base + normal[idx] * side * (street_half_width_m + setback + depth)
            poly = shapely.geometry.Polygon(np.concatenate([near, far[::-1]])).buffer(0)
            if not poly.is_empty:
                out.append(Building(poly, 0.0, float(rng.uniform(9.0, 28.0)), len(out)))
            pos = b + (rng.uniform(4.0, 9.0) if rng.random() < 0.2 else 0.0)
    return out, centre


# ----------------------------------------------------------------------------- hashing & noise

# Textures are evaluated in float32: local coordinates stay within a few km of the scene origin,
# where float32 resolves 0.2 mm, far below the finest pattern (1 cm mortar), at half the memory
# traffic of float64 on ~300k pixels a frame.
_F32 = np.float32
_U32 = np.uint32
_M32 = 0xFFFFFFFF
_UNIT_24 = _F32(1.0 / (1 << 24))


def _u32(c: np.ndarray) -> np.ndarray:
    """Lattice coordinates (integral floats or ints) as uint32, wrapping like int64 -> uint32.

    Through int32 for floats: one cast instead of two, the same bits for |c| < 2**31 (lattice
    indices here are below 1e7).
    """
    c = np.asarray(c)
    if c.dtype.kind == "f":
        return c.astype(np.int32).view(_U32)
    return c.astype(_U32)


def _avalanche(h: np.ndarray) -> np.ndarray:
    h ^= h >> _U32(16)
    h *= _U32(0x7FEB352D)
    h ^= h >> _U32(15)
    h *= _U32(0x846CA68B)
    h ^= h >> _U32(16)
    return h


def _mix_first(seed: int, c_u32: np.ndarray) -> np.ndarray:
    """The hash state after the first coordinate; the constant part of the mix folded in Python."""
    h0 = (seed * 0x9E3779B1 + 0x7F4A7C15) & _M32
    k = (0xC2B2AE3D + ((h0 << 6) & _M32) + (h0 >> 2)) & _M32
    return _avalanche((c_u32 * _U32(0x85EBCA77) + _U32(k)) ^ _U32(h0))


def _mix(h: np.ndarray, c_u32: np.ndarray) -> np.ndarray:
    return _avalanche(h ^ (c_u32 * _U32(0x85EBCA77) + _U32(0xC2B2AE3D) + (h << _U32(6)) + (h >> _U32(2))))


def _to_unit(h: np.ndarray) -> np.ndarray:
    """uint32 hash -> float32 in [0, 1) (the top 24 bits: float32 cannot round them up to 1)."""
    out = (h >> _U32(8)).astype(_F32)
    out *= _UNIT_24
    return out


def _hash(seed: int, *coords: np.ndarray) -> np.ndarray:
    """Deterministic hash of integer lattice coordinates to float32 in [0, 1)."""
    h = _mix_first(seed, _u32(coords[0]))
    for c in coords[1:]:
        h = _mix(h, _u32(c))
    return _to_unit(h)


def _value_noise(seed: int, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    ix, iy = np.floor(x), np.floor(y)
    fx, fy = x - ix, y - iy
    fx = fx * fx * (3 - 2 * fx)
    fy = fy * fy * (3 - 2 * fy)
    # the four corners share their first coordinate's half of the hash
    ux, uy = _u32(ix), _u32(iy)
    hx0, hx1 = _mix_first(seed, ux), _mix_first(seed, ux + _U32(1))
    uy1 = uy + _U32(1)
    a = _to_unit(_mix(hx0, uy))
    b = _to_unit(_mix(hx1, uy))
    c = _to_unit(_mix(hx0, uy1))
    d = _to_unit(_mix(hx1, uy1))
    ab = a + (b - a) * fx
    return ab + ((c + (d - c) * fx) - ab) * fy


def _lod(feature_m: float | np.ndarray, footprint_m: np.ndarray) -> np.ndarray:
    """Contrast weight of a pattern of size ``feature_m``: 1 when it spans >= 1.5 pixels, 0 under 0.5."""
    return np.clip(np.asarray(feature_m, _F32) / footprint_m - _F32(0.5), _F32(0.0), _F32(1.0))


def _where_visible(weight: np.ndarray) -> np.ndarray | None:
    """Indices of the pixels where a pattern of that LOD ``weight`` shows, None when it shows on
    (nearly) all: a pattern below the pixel footprint is not evaluated at all."""
    sel = np.flatnonzero(weight > 0)
    return None if len(sel) > 0.85 * len(weight) else sel


def _fbm(seed: int, x: np.ndarray, y: np.ndarray, scales_m: Sequence[float], footprint_m: np.ndarray,
         gains: Sequence[float] | None = None) -> np.ndarray:
    """Sum of value-noise octaves (zero mean), each faded by its level of detail."""
    gains = gains or [1.0] * len(scales_m)
    out = np.zeros(np.shape(x), _F32)
    for k, (sc, g) in enumerate(zip(scales_m, gains)):
        w = _lod(sc, footprint_m)
        sel = _where_visible(w)
        inv = _F32(1.0 / sc)
        if sel is None:
            out += _F32(g) * (_value_noise(seed + 101 * k, x * inv, y * inv) - _F32(0.5)) * w
        elif len(sel):
            out[sel] += _F32(g) * (_value_noise(seed + 101 * k, x[sel] * inv, y[sel] * inv) - _F32(0.5)) * w[sel]
    return out


def _speckle(seed: int, x: np.ndarray, y: np.ndarray, cell_m: float, prob: float,
             footprint_m: np.ndarray) -> np.ndarray:
    """Sparse light (+1) and dark (-1) spots, at most one per ``cell_m`` cell.

    Blob-like, location-unique marks (stones, stains, chewing gum) are what SIFT keys on.
    """
    out = np.zeros(np.shape(x), _F32)
    w = _lod(cell_m * 0.4, footprint_m)
    sel = np.flatnonzero(w > 0)
    inv = _F32(1.0 / cell_m)
    xs, ys = x[sel] * inv, y[sel] * inv
    cx, cy = np.floor(xs), np.floor(ys)
    # only cells that hold a spot (``prob`` of them) need the spot's position and size
    cand = np.flatnonzero(_hash(seed, cx, cy) < prob)
    sel, xs, ys, cx, cy = sel[cand], xs[cand], ys[cand], cx[cand], cy[cand]
    ox = _hash(seed + 1, cx, cy) * _F32(0.5) + _F32(0.25)
    oy = _hash(seed + 2, cx, cy) * _F32(0.5) + _F32(0.25)
    r = np.hypot(xs - cx - ox, ys - cy - oy)
    spot = r < _F32(0.12) + _F32(0.2) * _hash(seed + 3, cx, cy)
    sign = np.where(_hash(seed + 4, cx[spot], cy[spot]) < 0.5, _F32(-1.0), _F32(1.0))
    out[sel[spot]] = sign * w[sel[spot]]
    return out


# ----------------------------------------------------------------------------- lighting


@dataclass(frozen=True)
class Lighting:
    """Sun direction (azimuth clockwise from north), strengths, exposure and sky colours."""

    sun_azimuth_deg: float = 135.0
    sun_elevation_deg: float = 35.0
    sun_strength: float = 0.75
    ambient: float = 0.45
    exposure: float = 1.0
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    sky_zenith: tuple[float, float, float] = (0.30, 0.50, 0.85)
    sky_horizon: tuple[float, float, float] = (0.78, 0.86, 0.95)
    shadows: bool = True

    @staticmethod
    def morning() -> Lighting:
        return Lighting(105.0, 18.0, 0.80, 0.42, 1.05, (1.06, 0.98, 0.88), (0.35, 0.52, 0.82), (0.92, 0.85, 0.78))

    @staticmethod
    def noon() -> Lighting:
        return Lighting(180.0, 55.0, 0.70, 0.50, 1.0)

    @staticmethod
    def afternoon() -> Lighting:
        return Lighting(240.0, 30.0, 0.75, 0.45, 0.95, (1.03, 1.0, 0.95))

    @staticmethod
    def overcast() -> Lighting:
        return Lighting(180.0, 40.0, 0.10, 0.85, 0.95, (0.97, 0.99, 1.02), (0.62, 0.65, 0.70), (0.80, 0.82, 0.85), False)

    def with_exposure(self, exposure: float) -> Lighting:
        from dataclasses import replace

        return replace(self, exposure=exposure)

    def sun_vector(self) -> np.ndarray:
        az, el = math.radians(self.sun_azimuth_deg), math.radians(self.sun_elevation_deg)
        return np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])


def _c(rgb: Sequence[float]) -> np.ndarray:
    """A colour constant in the textures' float32."""
    return np.asarray(rgb, _F32)


def _rotate_rows(v_cols: np.ndarray, R: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``v @ R`` for rows given as columns (3, N), elementwise: a BLAS product would start threads
    that fight the other render process for the two cores."""
    R = np.asarray(R, _F32)
    for j in range(3):
        out[:, j] = v_cols[0] * R[0, j] + v_cols[1] * R[1, j] + v_cols[2] * R[2, j]
    return out


# display gamma as a table over 14-bit linear levels: within 0.1 of a grey level of the exact power
_GAMMA_LEVELS = 1 << 14
_GAMMA_LUT = (np.linspace(0.0, 1.0, _GAMMA_LEVELS) ** (1 / 1.15) * 255.0 + 0.5).astype(_F32)


def _gamma_255(linear: np.ndarray) -> np.ndarray:
    """Linear [0, 1] (clipped) -> gamma-encoded 0-255 + 0.5 (ready to truncate to uint8), float32."""
    idx = linear * _F32(_GAMMA_LEVELS - 1)
    np.clip(idx, 0, _GAMMA_LEVELS - 1, out=idx)
    idx += _F32(0.5)
    return _GAMMA_LUT[idx.astype(np.int32)]


@functools.lru_cache(maxsize=8)
def _camera_rays(K_bytes: bytes, width: int, height: int, ss: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit ray directions in the camera frame as columns (3, N) and the vignetting (height, width),
    float32: the same for every frame of a camera, so made once."""
    K = np.frombuffer(K_bytes, float).reshape(3, 3)
    U, V = np.meshgrid((np.arange(width * ss) + 0.5) / ss, (np.arange(height * ss) + 0.5) / ss)
    d = np.stack([(U - K[0, 2]) / K[0, 0], (V - K[1, 2]) / K[1, 1], np.ones_like(U)], -1).reshape(-1, 3)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    yy, xx = np.mgrid[0:height, 0:width]
    r2 = ((xx + 0.0 - K[0, 2]) ** 2 + (yy - K[1, 2]) ** 2) / (K[0, 0] ** 2)
    d32, vig = np.ascontiguousarray(d.T, _F32), (1.0 - 0.18 * r2).astype(_F32)
    d32.flags.writeable = vig.flags.writeable = False
    return d32, vig


# ----------------------------------------------------------------------------- the scene

_WALL, _ROOF, _GROUND, _VEHICLE = 0, 1, 2, 3
_ROUTE_CELL_M = 0.5  # nearest-route lookup cells (the route is densified every 0.5 m)
_ROUTE_TILE_BITS = 6  # 64 x 64 cells a tile

_BRICKS = np.array([[0.55, 0.27, 0.18], [0.62, 0.36, 0.24], [0.48, 0.30, 0.22], [0.70, 0.55, 0.38],
                    [0.42, 0.22, 0.17]])
_RENDERS = np.array([[0.86, 0.84, 0.78], [0.80, 0.76, 0.66], [0.72, 0.74, 0.75], [0.88, 0.80, 0.70],
                     [0.62, 0.66, 0.64], [0.78, 0.70, 0.62]])
_FRAMES = np.array([[0.93, 0.93, 0.90], [0.08, 0.08, 0.09], [0.12, 0.25, 0.16], [0.35, 0.22, 0.12],
                    [0.45, 0.47, 0.50], [0.50, 0.10, 0.10]], _F32)
_SIGNS = np.array([[0.70, 0.08, 0.08], [0.06, 0.22, 0.50], [0.05, 0.35, 0.18], [0.10, 0.10, 0.10],
                   [0.85, 0.65, 0.10], [0.45, 0.10, 0.45], [0.90, 0.90, 0.88]], _F32)
CAR_COLOURS = np.array([[0.62, 0.08, 0.07], [0.10, 0.15, 0.40], [0.75, 0.75, 0.77], [0.08, 0.08, 0.09],
                        [0.90, 0.90, 0.88], [0.25, 0.35, 0.30], [0.55, 0.55, 0.58], [0.70, 0.55, 0.20]])


@dataclass
class _Tri:
    """Per-triangle attributes of one mesh, indexed by primitive id."""

    kind: np.ndarray
    owner: np.ndarray  # building / vehicle index
    a_xy: np.ndarray  # wall: edge start (local)
    dir_xy: np.ndarray  # wall: unit edge direction
    edge_len: np.ndarray
    edge_id: np.ndarray


@dataclass
class StreetScene:
    """A ray-castable street scene; build it with :meth:`from_buildings`.

    ``origin_m`` is subtracted from all world coordinates before they reach Embree's float32;
    it is a whole kilometre derived from the buildings' extent, so texture coordinates are
    identical in every scene built from the same buildings.
    """

    origin_m: np.ndarray
    seed: int
    buildings: list[Building]
    vehicles: list[Vehicle]
    route_xy: np.ndarray | None
    _rc: object = field(repr=False)
    _tris: dict[int, _Tri] = field(repr=False)
    _bparams: dict[str, np.ndarray] = field(repr=False)
    _ground_fn: object = field(repr=False)
    _route: dict | None = field(repr=False)
    _meshes: dict[int, tuple[np.ndarray, np.ndarray]] = field(repr=False, default_factory=dict)

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_buildings(cls, buildings: Sequence[Building], ground: float | tuple[np.ndarray, object] = 0.0,
                       route_xy: np.ndarray | None = None, vehicles: Sequence[Vehicle] = (),
                       seed: int = 0, ground_margin_m: float = 300.0, ground_step_m: float = 4.0,
                       road_half_width_m: float | None = None) -> StreetScene:
        """Build the meshes.

        ``ground`` is a flat height (m) or ``(dtm_array, affine_transform)`` of a raster DTM.
        ``route_xy`` (n, 2) world metres gets a carriageway whose half-width follows the gap
        to the nearest building (``road_half_width_m`` caps it), kerbs and pavements beyond.
        Textures depend on ``seed`` and each building's ``id``, not on the vehicles.
        """
        import open3d as o3d
        import shapely

        if not buildings:
            raise InputError("StreetScene: no buildings given")
        bounds = np.array([b.polygon.bounds for b in buildings])
        lo, hi = bounds[:, :2].min(0), bounds[:, 2:].max(0)
        origin = np.array([math.floor((lo[0] + hi[0]) / 2000.0) * 1000.0,
                           math.floor((lo[1] + hi[1]) / 2000.0) * 1000.0, 0.0])
        ground_fn = _ground_function(ground)

        verts, tris, kind, owner, a_xy, dir_xy, elen, eid = [], [], [], [], [], [], [], []
        nv = 0
        for bi, b in enumerate(buildings):
            polys = list(b.polygon.geoms) if hasattr(b.polygon, "geoms") else [b.polygon]
            z0, z1 = b.ground_m - 1.0, b.roof_m
            for poly in polys:
                poly = shapely.geometry.polygon.orient(poly, 1.0)
                for ring in [poly.exterior, *poly.interiors]:
                    xy = np.asarray(ring.coords)[:, :2] - origin[:2]
                    for k in range(len(xy) - 1):
                        p, q = xy[k], xy[k + 1]
                        d = q - p
                        L = float(np.hypot(*d))
                        if L < 1e-3:
                            continue
                        verts += [[p[0], p[1], z0], [q[0], q[1], z0], [q[0], q[1], z1], [p[0], p[1], z1]]
                        tris += [[nv, nv + 1, nv + 2], [nv, nv + 2, nv + 3]]
                        nv += 4
                        e = len(eid)
                        for _ in range(2):
                            kind.append(_WALL)
                            owner.append(bi)
                            a_xy.append(p)
                            dir_xy.append(d / L)
                            elen.append(L)
                            eid.append(e)
                for t in shapely.constrained_delaunay_triangles(poly).geoms:
                    c = np.asarray(t.exterior.coords)[:3, :2] - origin[:2]
                    verts += [[c[0, 0], c[0, 1], z1], [c[1, 0], c[1, 1], z1], [c[2, 0], c[2, 1], z1]]
                    tris.append([nv, nv + 1, nv + 2])
                    nv += 3
                    kind.append(_ROOF)
                    owner.append(bi)
                    a_xy.append((0.0, 0.0))
                    dir_xy.append((1.0, 0.0))
                    elen.append(1.0)
                    eid.append(-1)
        rc = o3d.t.geometry.RaycastingScene()
        tables: dict[int, _Tri] = {}
        meshes: dict[int, tuple[np.ndarray, np.ndarray]] = {}

        def add(v: np.ndarray, f: np.ndarray) -> int:
            v, f = np.asarray(v, np.float32), np.asarray(f, np.uint32)
            g = rc.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
            meshes[g] = (v, f)
            return g

        gid = add(verts, tris)
        tables[gid] = _Tri(np.asarray(kind), np.asarray(owner), np.asarray(a_xy, _F32),
                           np.asarray(dir_xy, _F32), np.asarray(elen, _F32), np.asarray(eid))

        # ground: a height field over the buildings' extent plus a margin
        gx = np.arange(lo[0] - ground_margin_m, hi[0] + ground_margin_m + ground_step_m, ground_step_m)
        gy = np.arange(lo[1] - ground_margin_m, hi[1] + ground_margin_m + ground_step_m, ground_step_m)
        GX, GY = np.meshgrid(gx, gy)
        GZ = ground_fn(GX.ravel(), GY.ravel()).reshape(GX.shape)
        gv = np.stack([GX.ravel() - origin[0], GY.ravel() - origin[1], GZ.ravel()], 1).astype(np.float32)
        ny, nx = GX.shape
        i = (np.arange(ny - 1)[:, None] * nx + np.arange(nx - 1)[None, :]).ravel()
        gt = np.concatenate([np.stack([i, i + 1, i + nx + 1], 1), np.stack([i, i + nx + 1, i + nx], 1)])
        gid = add(gv, gt)
        n = len(gt)
        tables[gid] = _Tri(np.full(n, _GROUND), np.zeros(n, int), np.zeros((n, 2)), np.zeros((n, 2)),
                           np.ones(n), np.zeros(n, int))

        scene = cls(origin, seed, list(buildings), [], None if route_xy is None else np.asarray(route_xy, float),
                    rc, tables, _building_params(buildings, seed), ground_fn, None, meshes)
        if route_xy is not None:
            scene._route = scene._prepare_route(np.asarray(route_xy, float), road_half_width_m)
        return scene.with_vehicles(vehicles) if vehicles else scene

    def with_vehicles(self, vehicles: Sequence[Vehicle]) -> StreetScene:
        """The same scene with another set of parked vehicles (other meshes shared, textures unchanged)."""
        import open3d as o3d

        rc = o3d.t.geometry.RaycastingScene()
        tables: dict[int, _Tri] = {}
        meshes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for gid, tab in self._tris.items():
            if tab.kind[0] != _VEHICLE:
                v, f = self._meshes[gid]
                new = rc.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
                tables[new], meshes[new] = tab, (v, f)
        if vehicles:
            vv, vt, vo = [], [], []
            for vi, veh in enumerate(vehicles):
                corners, faces = _vehicle_box(veh, self._ground_fn, self.origin_m)
                vt += (faces + len(vv)).tolist()
                vv += corners.tolist()
                vo += [vi] * len(faces)
            v, f = np.asarray(vv, np.float32), np.asarray(vt, np.uint32)
            gid = rc.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
            n = len(f)
            tables[gid] = _Tri(np.full(n, _VEHICLE), np.asarray(vo), np.zeros((n, 2)), np.zeros((n, 2)),
                               np.ones(n), np.zeros(n, int))
            meshes[gid] = (v, f)
        return StreetScene(self.origin_m, self.seed, self.buildings, list(vehicles), self.route_xy, rc, tables,
                           self._bparams, self._ground_fn, self._route, meshes)

    def _prepare_route(self, route_xy: np.ndarray, cap_m: float | None) -> dict:
        """Densify the route and measure the free corridor each side by casting rays."""
        from scipy.ndimage import minimum_filter1d, uniform_filter1d
        from scipy.spatial import cKDTree

        seg_len = np.hypot(*np.diff(route_xy, axis=0).T)
        route_xy = np.concatenate([route_xy[:1], route_xy[1:][seg_len > 1e-6]])
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route_xy, axis=0).T))])
        s = np.arange(0.0, cum[-1], 0.5)
        x = np.interp(s, cum, route_xy[:, 0])
        y = np.interp(s, cum, route_xy[:, 1])
        tx, ty = np.gradient(x), np.gradient(y)
        tn = np.hypot(tx, ty)
        tx, ty = tx / tn, ty / tn
        z = self._ground_fn(x, y) + 1.0
        xyz = np.stack([x, y, z], 1)
        right = self.free_distance(xyz, np.stack([ty, -tx, 0 * tx], 1), 40.0)
        left = self.free_distance(xyz, np.stack([-ty, tx, 0 * tx], 1), 40.0)
        # a rolling minimum over 20 m keeps the kerb line straight past recesses
        clear = uniform_filter1d(minimum_filter1d(np.minimum(left, right), 41), 41)
        pavement = np.clip(0.3 * clear, 1.8, 4.0)
        half = np.clip(clear - pavement, 3.0, cap_m or 7.5)
        lx, ly = x - self.origin_m[0], y - self.origin_m[1]
        out = {"tree": cKDTree(np.stack([lx, ly], 1)), "s": s, "tx": tx, "ty": ty, "x": lx, "y": ly, "half_m": half}
        out["f32"] = {k: v.astype(_F32) for k, v in out.items() if k != "tree"}  # what the ground texture reads
        return out

    def road_half_width(self, chainage_m: np.ndarray) -> np.ndarray:
        """Half-width of the carriageway (kerb to centreline) along the route, metres."""
        if self._route is None:
            raise ValueError("scene has no route")
        return np.interp(chainage_m, self._route["s"], self._route["half_m"])

    # -- rendering ------------------------------------------------------------------------
    def render(self, cam_from_world_4x4: np.ndarray | None = None, K: np.ndarray | None = None,
               width: int = 640, height: int = 480, lighting: Lighting | None = None,
               position_m: Sequence[float] | None = None, yaw_deg: float | None = None,
               pitch_deg: float = 0.0, supersample: int = 1, noise_seed: int | None = None,
               auto_exposure: float | None = 0.32) -> np.ndarray:
        """Render one RGB image (uint8, height x width x 3).

        Give ``cam_from_world_4x4`` or ``position_m`` + ``yaw_deg``. ``supersample`` > 1 casts
        that many rays per pixel side and averages them (anti-aliasing). ``noise_seed`` adds
        sensor noise drawn from that seed. ``auto_exposure`` is the mean linear brightness a
        camera's auto-exposure aims for (gain limited to 0.8-2.2, then ``lighting.exposure``
        applies on top); None renders with ``lighting.exposure`` alone.
        """
        import open3d as o3d

        if cam_from_world_4x4 is None:
            if position_m is None or yaw_deg is None:
                raise ValueError("render: give cam_from_world_4x4 or position_m and yaw_deg")
            cam_from_world_4x4 = cam_from_world(position_m, yaw_deg, pitch_deg)
        K = pinhole_K() if K is None else np.asarray(K, float)
        light = lighting or Lighting()
        T = np.asarray(cam_from_world_4x4, float)
        R, t = T[:3, :3], T[:3, 3]
        centre = (-R.T @ t - self.origin_m).astype(_F32)
        ss = max(1, int(supersample))
        d_cam, vignette = _camera_rays(K.tobytes(), width, height, ss)
        rays = np.empty((d_cam.shape[1], 6), _F32)
        rays[:, :3] = centre
        d = rays[:, 3:]
        _rotate_rows(d_cam, R, out=d)  # unit directions stay unit under a rotation
        hit = self._rc.cast_rays(o3d.core.Tensor(rays))
        t_all = hit["t_hit"].numpy()
        ok = np.isfinite(t_all)
        rgb = np.empty((len(d), 3), _F32)
        rgb[~ok] = self._sky(d[~ok], light)
        if ok.any():
            t_hit = t_all[ok]
            d_ok = d[ok]
            p = centre + d_ok * t_hit[:, None]
            n = hit["primitive_normals"].numpy()[ok]
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), _F32(1e-9))
            dn = np.einsum("ij,ij->i", n, d_ok)
            n[dn > 0] *= -1
            footprint = t_hit / _F32(K[0, 0] * ss) / np.maximum(np.abs(dn), _F32(0.15))
            albedo = np.zeros((len(p), 3), _F32)
            g, pr = hit["geometry_ids"].numpy()[ok], hit["primitive_ids"].numpy()[ok].astype(np.int64)
            for gid, tab in self._tris.items():
                m = np.flatnonzero(g == gid)
                if not len(m):
                    continue
                k = tab.kind[pr[m]]
                for kind, fn in ((_WALL, self._tex_wall), (_ROOF, self._tex_roof), (_GROUND, self._tex_ground),
                                 (_VEHICLE, self._tex_vehicle)):
                    idx = m[k == kind]
                    if len(idx):
                        albedo[idx] = fn(p[idx], pr[idx], tab, footprint[idx])
            keep = np.exp(t_hit / _F32(-900.0))[:, None]  # aerial perspective: the share of the surface's own light
            rgb[ok] = albedo * (self._shade(p, n, light) * keep[:, 0])[:, None] + _c(light.sky_horizon) * (1 - keep)
        rgb *= _c(light.tint) * _F32(light.exposure)
        if auto_exposure:
            rgb *= _F32(np.clip(auto_exposure / max(float(rgb.mean(dtype=np.float64)), 1e-6), 0.8, 2.2))
        img = rgb.reshape(height * ss, width * ss, 3)
        if ss > 1:
            img = img.reshape(height, ss, width, ss, 3).mean(axis=(1, 3))
        img *= vignette[..., None]  # lens vignetting
        out = _gamma_255(img)
        if noise_seed is not None:
            out = out + np.random.default_rng(noise_seed).normal(0.0, 1.6, out.shape)
        return np.clip(out, 0, 255).astype(np.uint8)

    def ground_height(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        return self._ground_fn(np.asarray(x_m, float), np.asarray(y_m, float))

    def free_distance(self, xyz_m: np.ndarray, dir_xyz: np.ndarray, max_m: float = 50.0) -> np.ndarray:
        """Distance along each ray (world origin, unit direction) to the first surface, capped."""
        import open3d as o3d

        o = np.asarray(xyz_m, float) - self.origin_m
        rays = np.concatenate([o, np.asarray(dir_xyz, float)], 1).astype(np.float32)
        t = self._rc.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        return np.where(np.isfinite(t), np.minimum(t, max_m), max_m)

    # -- shading --------------------------------------------------------------------------
    def _shade(self, p: np.ndarray, n: np.ndarray, light: Lighting) -> np.ndarray:
        import open3d as o3d

        sun = light.sun_vector().astype(_F32)
        lam = np.clip(n[:, 0] * sun[0] + n[:, 1] * sun[1] + n[:, 2] * sun[2], 0.0, 1.0)
        lit = np.ones(len(p), bool)
        if light.shadows and light.sun_strength > 0.05:
            cand = lam > 0
            o = p[cand] + n[cand] * _F32(0.02)
            rays = np.concatenate([o, np.broadcast_to(sun, o.shape)], 1)
            occ = self._rc.test_occlusions(o3d.core.Tensor(rays), tnear=0.01, tfar=2000.0).numpy()
            lit[np.flatnonzero(cand)[occ.astype(bool)]] = False
        sky = 0.75 + 0.25 * n[:, 2]  # upward faces see more sky
        return light.ambient * sky + light.sun_strength * lam * lit

    def _sky(self, d: np.ndarray, light: Lighting) -> np.ndarray:
        w = np.sqrt(np.clip(d[:, 2], 0.0, 1.0))[:, None]
        col = _c(light.sky_horizon) * (1 - w) + _c(light.sky_zenith) * w
        # soft clouds on a plane 1 km up, fixed to the world
        h = _F32(1000.0) / np.maximum(d[:, 2], _F32(0.05))
        cx, cy = d[:, 0] * h / 400.0, d[:, 1] * h / 400.0
        c = _value_noise(self.seed + 7, cx, cy) * 0.6 + _value_noise(self.seed + 8, cx * 3, cy * 3) * 0.4
        cloud = np.clip((c - 0.55) * 2.5, 0, 1)[:, None] * 0.6
        return col * (1 - cloud) + _c([0.95, 0.95, 0.96]) * cloud

    # -- textures -------------------------------------------------------------------------
    def _tex_roof(self, p, pr, tab, fp):
        g = _fbm(self.seed + 3, p[:, 0], p[:, 1], [2.0, 0.4, 0.1], fp)
        return _c([0.35, 0.33, 0.32]) * (1 + 0.5 * g)[:, None]

    def _tex_wall(self, p, pr, tab, fp):
        bp = self._bparams
        seed = self.seed
        b = tab.owner[pr]
        e = tab.edge_id[pr]
        L = tab.edge_len[pr]
        u = np.einsum("ij,ij->i", p[:, :2] - tab.a_xy[pr], tab.dir_xy[pr])
        z = p[:, 2] - bp["ground"][b]
        top = bp["roof"][b] - bp["ground"][b]
        mat = bp["material"][b]
        base = bp["wall"][b]

        # window grid: bays centred on the wall, storeys above a taller ground floor
        bay = bp["bay"][b]
        nb = np.maximum(1, np.floor(L / bay))
        bu = (u - (L - nb * bay) / 2) / bay
        bi = np.floor(bu)
        fu = bu - bi
        in_bay = (bi >= 0) & (bi < nb)
        gf = bp["gf"][b]
        storey = bp["storey"][b]
        fv = (z - gf) / storey
        fi = np.floor(fv)
        fz = fv - fi
        upper = in_bay & (fi >= 0) & (z < top - 1.0)
        ww, wh, sill = bp["win_w"][b], bp["win_h"][b], bp["sill"][b]
        wx = np.abs(fu - 0.5) * bay
        wz = (fz - sill) * storey
        win = upper & (wx < ww / 2) & (wz > 0) & (wz < wh)
        sl = upper & (wx < ww / 2 + 0.08) & (((wz > -0.12) & (wz <= 0)) | ((wz >= wh) & (wz < wh + 0.15)))
        gfm = in_bay & (z < gf) & (z >= 0)
        # windows, sills and shopfronts (fascia down to the stall riser) paint over the wall
        # entirely: masonry and grime are evaluated on the rest only
        shopfront = gfm & (z > 0.55) & (z < gf - 0.25)
        shopfront[shopfront] = (_hash(seed + 51, b[shopfront], e[shopfront], np.floor(bi[shopfront] / 2))
                                < bp["shop_p"][b[shopfront]])
        bare = np.flatnonzero(~(win | sl | shopfront))
        col = base.copy()

        # masonry: bricks, stone blocks or panels, each unit with its own tone
        mat_bare = mat[bare]
        for m_id, bw, bh, mortar_w, var in ((0, 0.225, 0.075, 0.012, 0.5), (1, 0.90, 0.45, 0.015, 0.3),
                                            (3, 1.50, 1.20, 0.025, 0.2)):
            mm = bare[mat_bare == m_id]
            if not len(mm):
                continue
            uu, zz = u[mm], z[mm]
            row = np.floor(zz / bh)
            uo = uu + (row % 2) * bw * 0.5
            ci = np.floor(uo / bw)
            tone = 1.0 + var * (_hash(seed + 11, b[mm], e[mm], ci, row) - 0.5)
            joint = ((uo - ci * bw) < mortar_w) | ((zz - row * bh) < mortar_w)
            jl = _lod(bh, fp[mm])[:, None]
            c = base[mm] * tone[:, None]
            mortar = _c([0.72, 0.70, 0.66]) if m_id == 0 else base[mm] * 0.6
            col[mm] = np.where(joint[:, None], c * (1 - jl) + mortar * jl, c)

        # grime and stains at several scales, with vertical rain streaks
        ue, zb, fb = u[bare] + 37.0 * e[bare], z[bare], fp[bare]
        grime = _fbm(seed + 21, ue, zb, [3.0, 0.8, 0.2, 0.05], fb, [0.35, 0.25, 0.2, 0.15])
        streak = (_value_noise(seed + 23, ue / 0.15, zb / 6.0) - 0.5) * _lod(0.15, fb) * 0.25
        stain = 0.3 * _speckle(seed + 25, ue, zb, 0.12, 0.25, fb) + 0.2 * _speckle(seed + 27, ue, zb, 0.4, 0.2, fb)
        splash = 0.75 + 0.25 * np.clip(zb, 0, 1)  # splash-back near the pavement
        col[bare] *= ((1.0 + grime + streak + stain) * splash)[:, None]

        frame_w = bp["frame_w"][b]
        inner = win & (wx < ww / 2 - frame_w) & (wz > frame_w) & (wz < wh - frame_w)
        wid = _hash(seed + 31, b, e, bi, fi)
        col = self._window(col, win & ~inner, inner, b, e, bi, fi, wx, wz, ww, wh, wid, fp)
        col[sl] = _c([0.82, 0.80, 0.75]) * (0.9 + 0.2 * wid[sl, None])
        band = bp["band"][b] & (fi >= 0) & (fz < 0.06) & (z < top - 1.0)
        col[band] = col[band] * 0.7 + 0.3 * _c([0.85, 0.83, 0.78])

        if gfm.any():
            col[gfm] = self._ground_floor(col[gfm], b[gfm], e[gfm], bi[gfm], fu[gfm], z[gfm], bay[gfm],
                                          gf[gfm], fp[gfm])
        cop = z > top - 0.25  # parapet coping
        col[cop] = col[cop] * 0.55 + 0.45 * _c([0.75, 0.74, 0.72])
        return col

    def _window(self, col, frame, inner, b, e, bi, fi, wx, wz, ww, wh, wid, fp):
        bp, seed = self._bparams, self.seed
        col = col.copy()
        col[frame] = bp["frame"][b[frame]] * (0.85 + 0.3 * _hash(seed + 41, b[frame], e[frame], bi[frame], fi[frame]))[:, None]
        if not inner.any():
            return col
        i = inner
        r = wz[i] / wh[i]
        refl = _fbm(seed + 45, wx[i] + 7.0 * bi[i] + 13.0 * e[i], wz[i] + 5.0 * fi[i], [0.5, 0.15, 0.05], fp[i],
                    [0.5, 0.4, 0.3])
        glass = _c([0.10, 0.13, 0.17]) + (0.20 * wid[i] + 0.12 * r + refl)[:, None] * _c([0.7, 0.8, 1.0])
        glass[wid[i] > 0.93] = _c([0.85, 0.70, 0.40])  # a lit room
        # curtains / blinds on some windows
        cur_h = _hash(seed + 43, b[i], e[i], bi[i], fi[i])
        blind = (wid[i] > 0.55) & (wid[i] < 0.75) & (r > 1.0 - cur_h)
        slat = (np.floor(wz[i] / 0.05) % 2 == 0) & (_lod(0.05, fp[i]) > 0.5)
        cc = _c([0.80, 0.76, 0.66]) * (0.8 + 0.3 * cur_h)[:, None]
        glass[blind] = np.where(slat[blind, None], cc[blind] * 0.85, cc[blind])
        # glazing bars in the building's style
        style = bp["mullion"][b[i]]
        mw = bp["frame_w"][b[i]] * 0.6
        xs, zs, wwi, whi = wx[i], wz[i], ww[i], wh[i]
        bar = (style == 1) & ((xs < mw / 2) | (np.abs(zs - 0.66 * whi) < mw / 2))
        bar |= (style == 2) & ((np.abs(xs - wwi / 6) < mw / 2) | (np.abs(zs - whi / 2) < mw / 2))
        bar |= (style == 3) & (np.abs(((xs + wwi / 2) / (wwi / 3)) % 1.0 - 0.5) * (wwi / 3) > wwi / 6 - mw / 2)
        glass[bar] = bp["frame"][b[i]][bar]
        col[i] = glass
        return col

    def _ground_floor(self, col, b, e, bi, fu, z, bay, gf, fp):
        seed = self.seed
        shop_key = np.floor(bi / 2)
        h = _hash(seed + 51, b, e, shop_key)
        shop = h < self._bparams["shop_p"][b]
        out = col.copy()
        x = fu * bay
        if shop.any():  # shopfront: fascia with glyphs, big window with goods, door
            s = shop
            sign_lo, sign_hi = gf[s] - 0.95, gf[s] - 0.25
            sign_c = _SIGNS[(h[s] * 997).astype(int) % len(_SIGNS)]
            in_sign = (z[s] >= sign_lo) & (z[s] < sign_hi)
            c = out[s]
            c[in_sign] = sign_c[in_sign]
            # glyphs: 5x7 dot matrices in 0.32 m cells, in a contrasting colour
            gu = (x[s] + (bi[s] % 2) * bay[s]) / 0.32
            ci = np.floor(gu)
            gx = np.floor((gu - ci) * 6)
            gy = np.floor((z[s] - sign_lo - 0.1) / 0.5 * 7)
            on = in_sign & (gx >= 0.5) & (gx < 5.5) & (gy >= 0) & (gy < 7)
            on &= _hash(seed + 53, b[s], e[s], shop_key[s], ci, gx, gy) > 0.45
            on &= _hash(seed + 54, b[s], e[s], shop_key[s], ci) > 0.15  # word spaces
            on &= _lod(0.055, fp[s]) > 0.3
            txt = np.where((sign_c.sum(1) > 1.8)[:, None], 0.08, 0.95)
            c[on] = np.broadcast_to(txt, c.shape)[on]
            win = (z[s] >= 0.55) & (z[s] < sign_lo - 0.15) & (x[s] > 0.12) & (x[s] < bay[s] - 0.12)
            door = (_hash(seed + 55, b[s], e[s], bi[s]) < 0.3) & (np.abs(x[s] - bay[s] / 2) < 0.5) & (z[s] < 2.2)
            rr = (z[s] - 0.55) / np.maximum(sign_lo - 0.7, 0.5)
            interior = _fbm(seed + 57, x[s] * 3 + 17 * bi[s], z[s] * 3, [0.6, 0.25, 0.08], fp[s], [0.5, 0.4, 0.3])
            glass = _c([0.18, 0.20, 0.22]) + 0.10 * rr[:, None] + interior[:, None] * 0.6
            gi, gj = np.floor((x[s] + 7.0 * bi[s]) / 0.16), np.floor(z[s] / 0.22)
            gh = _hash(seed + 58, b[s], e[s], gi, gj)
            goods = (gh < 0.45) & (_lod(0.1, fp[s]) > 0.3)
            gc = _SIGNS[(gh * 1e4).astype(int) % len(_SIGNS)] * 0.8 + 0.1
            glass[goods] = glass[goods] * 0.4 + gc[goods] * 0.6
            c[win] = glass[win]
            c[door] = _c([0.12, 0.10, 0.09]) + 0.2 * h[s][door, None]
            frm = (z[s] < sign_lo) & ~win & ~door & (z[s] > 0.55)
            c[frm] = sign_c[frm] * 0.5 + 0.15
            out[s] = c
        ns = ~shop
        if ns.any():  # houses and offices: doors and windows
            d_ = _hash(seed + 59, b[ns], e[ns], bi[ns])
            door = (d_ < 0.25) & (np.abs(x[ns] - bay[ns] / 2) < 0.55) & (z[ns] < 2.3)
            win = (d_ >= 0.25) & (np.abs(x[ns] - bay[ns] / 2) < 0.6) & (z[ns] > 0.9) & (z[ns] < 2.4)
            c = out[ns]
            dc = _FRAMES[(d_ * 61).astype(int) % len(_FRAMES)] * 0.8
            panel = (np.abs(x[ns] - bay[ns] / 2) > 0.4) | (np.abs(z[ns] - 1.2) < 0.04)
            c[door] = np.where(panel[door, None], dc[door] * 0.7, dc[door])
            c[win] = _c([0.15, 0.18, 0.21]) + 0.25 * d_[win, None]
            out[ns] = c
        return out

    def _tex_ground(self, p, pr, tab, fp):
        x, y = p[:, 0], p[:, 1]
        if self._route is None:
            return self._asphalt(x, y, fp)
        # kerbs, pavements and markings lie within 40 m of the route; beyond it is plain asphalt
        j, dx, dy = self._nearest_route_sample(x, y)
        near = np.flatnonzero(dx * dx + dy * dy < _F32(40.0 ** 2))
        f, j, dx, dy = self._route["f32"], j[near], dx[near], dy[near]
        s = f["s"][j] + dx * f["tx"][j] + dy * f["ty"][j]
        lat = dx * f["ty"][j] - dy * f["tx"][j]  # positive to the right of travel
        W = f["half_m"][j]
        a = np.abs(lat)
        kerb = (a >= W) & (a < W + 0.3)
        pave = (a >= W + 0.3) & (a < W + 12.0)
        col = np.empty((len(p), 3), _F32)
        asphalt = np.ones(len(p), bool)
        asphalt[near[kerb | pave]] = False
        if kerb.any():
            k = kerb
            blk = np.floor(s[k] / 0.9)
            tone = 0.62 + 0.12 * _hash(self.seed + 61, blk, np.sign(lat[k]))
            joint = ((s[k] - blk * 0.9) < 0.015) & (_lod(0.05, fp[near[k]]) > 0.5)
            top_edge = np.abs(a[k] - W[k] - 0.15) < 0.02
            c = np.repeat(tone[:, None], 3, 1) * _c([1.0, 1.0, 0.97])
            c[joint | top_edge] *= 0.6
            col[near[k]] = c
        if pave.any():
            col[near[pave]] = self._paving(s[pave], a[pave], fp[near[pave]], np.sign(lat[pave]))
        col[asphalt] = self._asphalt(x[asphalt], y[asphalt], fp[asphalt])
        road = a < W
        if road.any():
            r = near[road]
            col[r] = self._markings(col[r], s[road], lat[road], W[road], fp[r])
        return col

    def _nearest_route_sample(self, x, y):
        """The densified route sample nearest each ground point, and the offset (dx, dy) to it.

        Read from tiles of 0.5 m cells that hold the sample nearest each cell's centre (made
        once per scene, when a frame first sees them), then refined among that sample and its
        two neighbours: a k-d query per pixel cost more than the rest of the ground texture.
        Points with no sample within ~40 m get index 0 and a large offset.
        """
        rt, f = self._route, self._route["f32"]
        tiles = rt.setdefault("tiles", {})
        n = len(f["s"])
        cx = np.floor(x * _F32(1 / _ROUTE_CELL_M)).astype(np.int64)
        cy = np.floor(y * _F32(1 / _ROUTE_CELL_M)).astype(np.int64)
        kx, ky = cx >> _ROUTE_TILE_BITS, cy >> _ROUTE_TILE_BITS
        keys, first, inv = np.unique((kx << 24) + ky, return_index=True, return_inverse=True)
        stack = np.empty((len(keys), 1 << _ROUTE_TILE_BITS, 1 << _ROUTE_TILE_BITS), np.int32)
        for i, key in enumerate(keys.tolist()):
            tile = tiles.get(key)
            if tile is None:
                tile = tiles[key] = self._route_tile(int(kx[first[i]]), int(ky[first[i]]), n)
            stack[i] = tile
        mask = (1 << _ROUTE_TILE_BITS) - 1
        j0 = stack[inv.ravel(), cy & mask, cx & mask]
        best = np.clip(j0, 0, n - 1)
        dx, dy = x - f["x"][best], y - f["y"][best]
        d2 = np.where(j0 < n, dx * dx + dy * dy, np.inf)
        for step in (-1, 1):
            jj = np.clip(best + step, 0, n - 1)
            ex, ey = x - f["x"][jj], y - f["y"][jj]
            e2 = ex * ex + ey * ey
            better = (e2 < d2) & (j0 < n)
            best = np.where(better, jj, best)
            dx, dy, d2 = np.where(better, ex, dx), np.where(better, ey, dy), np.where(better, e2, d2)
        far = j0 >= n
        dx[far] = dy[far] = _F32(1e6)
        return best, dx, dy

    def _route_tile(self, kx: int, ky: int, n: int) -> np.ndarray:
        """Nearest route sample to each cell centre of tile (kx, ky); ``n`` where none is within 41 m."""
        side = 1 << _ROUTE_TILE_BITS
        tree = self._route["tree"]
        half_diag_m = side * _ROUTE_CELL_M / math.sqrt(2)
        centre = (np.array([kx, ky]) * side + side / 2) * _ROUTE_CELL_M
        if tree.query(centre, k=1)[0] > 41.0 + half_diag_m:
            return np.full((side, side), n, np.int32)
        c = (np.arange(side) + 0.5) * _ROUTE_CELL_M
        gx, gy = np.meshgrid(kx * side * _ROUTE_CELL_M + c, ky * side * _ROUTE_CELL_M + c)
        _d, j = tree.query(np.stack([gx.ravel(), gy.ravel()], 1), k=1, distance_upper_bound=41.0)
        return j.reshape(side, side).astype(np.int32)

    def _asphalt(self, x, y, fp):
        seed = self.seed
        g = _fbm(seed + 71, x, y, [6.0, 1.5, 0.35, 0.08, 0.03], fp, [0.3, 0.25, 0.3, 0.4, 0.5])
        g += (0.45 * _speckle(seed + 72, x, y, 0.07, 0.4, fp) + 0.4 * _speckle(seed + 74, x, y, 0.2, 0.35, fp)
              + 0.3 * _speckle(seed + 76, x, y, 0.6, 0.3, fp))
        c = _c([0.27, 0.27, 0.28]) * (1 + g)[:, None]
        c[_value_noise(seed + 73, x / 7.0, y / 7.0) > 0.78] *= 0.78  # repair patches
        # cracks: thin dark lines along a noise level set
        crack = (np.abs(_value_noise(seed + 75, x / 1.7, y / 1.7) - 0.5) < 0.006) & (_lod(0.04, fp) > 0.5)
        crack &= _value_noise(seed + 80, x / 5.0, y / 5.0) > 0.65
        c[crack] *= 0.45
        # manhole covers on a 12 m lattice
        cx, cy = np.floor(x / 12.0), np.floor(y / 12.0)
        mx = (cx + 0.2 + 0.6 * _hash(seed + 78, cx, cy)) * 12.0
        my = (cy + 0.2 + 0.6 * _hash(seed + 79, cx, cy)) * 12.0
        rr = np.hypot(x - mx, y - my)
        cov = (_hash(seed + 77, cx, cy) < 0.35) & (rr < 0.35)
        grid = ((np.floor((x - mx) / 0.06) + np.floor((y - my) / 0.06)) % 2 == 0) & (_lod(0.06, fp) > 0.5)
        c[cov] = np.where(grid[cov, None], 0.18, 0.30)
        c[cov & (rr > 0.31)] = 0.15
        return c

    def _paving(self, s, a, fp, side):
        seed = self.seed
        bs = 0.45
        row = np.floor(a / bs)
        cs = s + (row % 2) * bs * 0.5
        ci = np.floor(cs / bs)
        tone = 0.52 + 0.24 * _hash(seed + 81, ci, row, side)
        c = np.repeat(tone[:, None], 3, 1) * _c([1.0, 0.98, 0.94])
        joint = (((cs - ci * bs) < 0.012) | ((a - row * bs) < 0.012)) & (_lod(0.04, fp) > 0.5)
        c[joint] *= 0.55
        c *= (1 + _fbm(seed + 83, s, a * side, [2.0, 0.3, 0.05], fp, [0.2, 0.2, 0.3])
              + 0.3 * _speckle(seed + 84, s, a * side, 0.08, 0.3, fp))[:, None]
        gum = (_hash(seed + 85, np.floor(s / 0.15), np.floor(a / 0.15), side) < 0.04) & (_lod(0.06, fp) > 0.5)
        c[gum] *= 0.6
        return c

    def _markings(self, c, s, lat, W, fp):
        c = c.copy()
        white = _c([0.85, 0.85, 0.82])
        yellow = _c([0.85, 0.70, 0.15])
        wear = 0.75 + 0.25 * _value_noise(self.seed + 91, s / 0.3, lat / 0.3)
        centre = (np.abs(lat) < 0.05) & ((s % 9.0) < 4.0)
        lane_l = (np.abs(lat + W / 2) < 0.05) & ((s % 6.0) < 2.0) & (W > 5.0)
        edge = (np.abs(np.abs(lat) - (W - 0.35)) < 0.05) & (s % 40.0 < 25.0)
        dyl = (np.abs(np.abs(lat) - (W - 0.18)) < 0.035) | (np.abs(np.abs(lat) - (W - 0.08)) < 0.035)
        for m, colr in ((centre, white), (lane_l, white), (edge, white), (dyl, yellow)):
            c[m] = colr * wear[m, None]
        # give-way chevrons every so often, unique per place
        k = np.floor(s / 75.0)
        tri = (_hash(self.seed + 93, k) < 0.5) & (np.abs((s % 75.0) - 30.0) < 1.0) & (lat < 0) & (lat > -W + 0.5)
        chev = tri & ((np.floor(lat / 0.6) % 2) == 0)
        c[chev] = white * wear[chev, None]
        return c

    def _tex_vehicle(self, p, pr, tab, fp):
        vi = tab.owner[pr]
        out = np.empty((len(p), 3), _F32)
        for k in np.unique(vi):
            m = vi == k
            v = self.vehicles[k]
            yaw = math.radians(v.yaw_deg)
            f = np.array([math.sin(yaw), math.cos(yaw)])
            rel = p[m, :2] - (np.array([v.x_m, v.y_m]) - self.origin_m[:2])
            lon = rel @ f
            lat = rel @ np.array([f[1], -f[0]])
            zc = p[m, 2] - float(self._ground_fn(np.array([v.x_m]), np.array([v.y_m]))[0])
            h = v.height_m
            c = np.tile(np.asarray(v.colour), (m.sum(), 1))
            glass = (zc > 0.55 * h) & (zc < 0.92 * h) & (np.abs(lon) < 0.42 * v.length_m)
            c[glass] = _c([0.12, 0.14, 0.17]) + 0.1 * (zc[glass, None] / h)
            wheel = (zc < 0.38) & (np.abs(np.abs(lon) - 0.32 * v.length_m) < 0.33)
            c[wheel] = 0.05
            hub = wheel & (np.hypot(np.abs(lon) - 0.32 * v.length_m, zc - 0.32) < 0.14)
            c[hub] = _c([0.55, 0.55, 0.57])
            ends = np.abs(np.abs(lon) - v.length_m / 2) < 0.02
            plate = ends & (np.abs(lat) < 0.26) & (zc > 0.35) & (zc < 0.47)
            c[plate] = np.where((lon[plate] > 0)[:, None], [0.92, 0.92, 0.90], [0.90, 0.75, 0.10])
            g = _hash(self.seed + 95 + int(v.id), np.floor(lat / 0.05), np.floor(zc / 0.09))
            c[plate & (g > 0.5) & (np.abs(lat) < 0.22) & (zc > 0.37) & (zc < 0.45)] = 0.05
            out[m] = c * (1.0 + 0.15 * (zc / h - 0.5))[:, None]
        return out


def _vehicle_box(v: Vehicle, ground_fn, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    yaw = math.radians(v.yaw_deg)
    f = np.array([math.sin(yaw), math.cos(yaw)])
    r = np.array([f[1], -f[0]])
    z0 = float(ground_fn(np.array([v.x_m]), np.array([v.y_m]))[0])
    c = np.array([v.x_m, v.y_m]) - origin[:2]
    corners = []
    for zz in (z0 + 0.12, z0 + v.height_m):
        for sl, sw in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            xy = c + f * sl * v.length_m / 2 + r * sw * v.width_m / 2
            corners.append([xy[0], xy[1], zz])
    faces = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5],
                      [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    return np.asarray(corners), faces


def _ground_function(ground):
    """Ground height z(x, y): a constant, or bilinear in a DTM raster (NaN -> median)."""
    if isinstance(ground, (int, float)):
        g = float(ground)
        return lambda x, y: np.full(np.shape(x), g)
    arr, transform = ground
    arr = np.asarray(arr, float)
    inv = ~transform
    fill = float(np.nanmedian(arr))
    arr = np.where(np.isfinite(arr), arr, fill)

    def fn(x, y):
        col, row = inv * (np.asarray(x, float), np.asarray(y, float))
        col, row = np.asarray(col) - 0.5, np.asarray(row) - 0.5
        c0 = np.clip(np.floor(col).astype(int), 0, arr.shape[1] - 2)
        r0 = np.clip(np.floor(row).astype(int), 0, arr.shape[0] - 2)
        fc, fr = np.clip(col - c0, 0, 1), np.clip(row - r0, 0, 1)
        return (arr[r0, c0] * (1 - fc) * (1 - fr) + arr[r0, c0 + 1] * fc * (1 - fr)
                + arr[r0 + 1, c0] * (1 - fc) * fr + arr[r0 + 1, c0 + 1] * fc * fr)

    return fn


def _building_params(buildings: Sequence[Building], seed: int) -> dict[str, np.ndarray]:
    """Per-building architectural style, drawn from the building's id and the seed."""
    ids = np.array([b.id for b in buildings])
    hs = [_hash(seed + 1000 + k, ids) for k in range(16)]
    material = np.select([hs[0] < 0.45, hs[0] < 0.6, hs[0] < 0.85], [0, 1, 2], 3)
    wall = np.where((material == 0)[:, None], _BRICKS[(hs[1] * len(_BRICKS)).astype(int)],
                    _RENDERS[(hs[1] * len(_RENDERS)).astype(int)]).astype(_F32)
    storey = 2.9 + 0.9 * hs[2]
    bay = 2.2 + 1.8 * hs[4]
    return {
        "ground": np.array([b.ground_m for b in buildings], _F32),
        "roof": np.array([b.roof_m for b in buildings], _F32),
        "material": material,
        "wall": wall,
        "storey": storey,
        "gf": storey + 0.3 + 1.0 * hs[3],
        "bay": bay,
        "win_w": bay * (0.40 + 0.3 * hs[5]),
        "win_h": storey * (0.45 + 0.2 * hs[6]),
        "sill": 0.22 + 0.1 * hs[7],
        "frame_w": 0.05 + 0.07 * hs[8],
        "frame": _FRAMES[(hs[9] * len(_FRAMES)).astype(int)].astype(_F32),
        "mullion": (hs[10] * 4).astype(int),
        "band": hs[11] < 0.5,
        "shop_p": np.where(hs[12] < 0.6, 0.8, 0.1).astype(_F32),
    }


# ----------------------------------------------------------------------------- demo


def sift_count(rgb: np.ndarray) -> int:
    """Number of OpenCV SIFT keypoints on an image (default settings)."""
    import cv2

    return len(cv2.SIFT_create().detect(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), None))


def demo_scene(seed: int = 1) -> tuple[StreetScene, np.ndarray]:
    """The box street of :func:`box_street_buildings` with four parked cars, and its centreline."""
    buildings, route = box_street_buildings(seed=seed)
    cars = [Vehicle(3.6 * side, float(y), 0.0, colour=tuple(CAR_COLOURS[i % len(CAR_COLOURS)]), id=i)
            for i, (side, y) in enumerate([(1, 30), (-1, 52), (1, 75), (-1, 110)])]
    return StreetScene.from_buildings(buildings, 0.0, route, cars, seed=seed), route


def _demo(out_dir: Path) -> None:
    import time

    import cv2

    out_dir.mkdir(parents=True, exist_ok=True)
    scene, _ = demo_scene()
    for i, (y, light) in enumerate([(10.0, Lighting.morning()), (40.0, Lighting.noon()),
                                     (40.0, Lighting.overcast()), (90.0, Lighting.afternoon())]):
        t0 = time.perf_counter()
        img = scene.render(position_m=(-1.5, y, 1.6), yaw_deg=0.0, lighting=light, noise_seed=i)
        dt = time.perf_counter() - t0
        path = out_dir / f"demo_{i}.jpg"
        cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])
        print(f"{path}: {dt * 1000:.0f} ms, {sift_count(img)} OpenCV SIFT keypoints, "
              f"{path.stat().st_size / 1024:.0f} KiB")


if __name__ == "__main__":
    import sys

    _demo(Path(sys.argv[1] if len(sys.argv) > 1 else "render_demo"))
