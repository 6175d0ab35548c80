"""An Autoware map folder::

    lanelet2_map.osm                 pose-estimator areas (see lanelet2_osm)
    pointcloud_map/<ix>_<iy>.pcd     the map packs' points, re-projected into the map frame and
                                     re-tiled on an axis-aligned grid there
    pointcloud_map_metadata.yaml     Autoware's tile index (x_resolution, y_resolution, tile: [x_min, y_min])
    map_projector_info.yaml          the projector that makes local_x/local_y and the tiles right

The packs' tiles are squares in the project CRS; the map frame is a different projection, so
the squares would be slightly rotated there. Autoware's differential loader selects tiles by
their axis-aligned bounds in the map frame, hence the re-tiling.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from geoloc_studio.export.lanelet2_osm import DEFAULT_HALF_WIDTH_M, osm_document
from geoloc_studio.export.mapframe import MapFrame
from geoloc_studio.export.registry import Exporter
from geoloc_studio.fsutil import atomic_write_bytes, atomic_write_text

TILE_M = 20.0


def pcd_xyzrgb(xyz: np.ndarray, rgb: np.ndarray) -> bytes:
    """Binary PCD v0.7 with PCL's PointXYZRGB layout: float x y z, rgb packed into a float."""
    n = len(xyz)
    header = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\n"
              f"TYPE F F F F\nCOUNT 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n")
    rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4")])
    rec["x"], rec["y"], rec["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    c = rgb.astype(np.uint32)
    rec["rgb"] = (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]
    return header.encode("ascii") + rec.tobytes()


def map_points(ctx, frame: MapFrame, stretches) -> tuple[np.ndarray, np.ndarray]:
    """Every verified pack's points in the map frame (float64) and their colours."""
    from geoloc_studio.mapping.mappack import MapPack

    xyz, rgb = [np.zeros((0, 3))], [np.zeros((0, 3), np.uint8)]
    for st in stretches:
        data = MapPack.open(ctx.root / st.pack.path, verify=False).load()  # verified when the export began
        xy = frame.from_project(data.points_m[:, :2])
        xyz.append(np.column_stack([xy, data.points_m[:, 2] + frame.height_offset_m]))
        rgb.append(data.colors)
    return np.concatenate(xyz), np.concatenate(rgb)


def write(ctx, folder: Path, options: dict) -> list[str]:
    frame = MapFrame.for_project(ctx, options.get("projector") or "LocalCartesianUTM")
    packs = ctx.exportable_packs()
    half = float(options.get("area_half_width_m") or DEFAULT_HALF_WIDTH_M)
    osm, n_areas = osm_document(ctx, frame, half, int(options.get("id_start") or 1))
    atomic_write_text(folder / "lanelet2_map.osm", osm)
    atomic_write_text(folder / "map_projector_info.yaml", frame.yaml())
    xyz, rgb = map_points(ctx, frame, packs)
    ij = np.floor(xyz[:, :2] / TILE_M).astype(np.int64)
    meta = [f"x_resolution: {TILE_M:.1f}", f"y_resolution: {TILE_M:.1f}"]
    keys, inverse = (np.unique(ij, axis=0, return_inverse=True) if len(ij) else (np.zeros((0, 2), int), np.zeros(0, int)))
    inverse = np.asarray(inverse).ravel()
    (folder / "pointcloud_map").mkdir()
    for t, (ix, iy) in enumerate(keys):
        sel = inverse == t
        name = f"{ix}_{iy}.pcd"
        atomic_write_bytes(folder / "pointcloud_map" / name, pcd_xyzrgb(xyz[sel], rgb[sel]))
        meta.append(f"{name}: [{ix * TILE_M:.1f}, {iy * TILE_M:.1f}]")
    atomic_write_text(folder / "pointcloud_map_metadata.yaml", "\n".join(meta) + "\n")
    origin = (f"origin {frame.origin_lat_deg:.7f}, {frame.origin_lon_deg:.7f}" if frame.projector != "Local"
              else f"{ctx.crs} minus ({frame.offset_xy_m[0]:.0f}, {frame.offset_xy_m[1]:.0f})")
    return [f"Autoware map folder: {frame.projector} ({origin}), lanelet2_map.osm with {n_areas} areas, "
            f"pointcloud_map/ {len(xyz):,} points from {len(packs)} pack(s) in {len(keys)} tiles of {TILE_M:g} m"]


EXPORTER = Exporter(name="autoware", description="Autoware map folder: lanelet2_map.osm, pointcloud_map/, "
                    "map_projector_info.yaml", write=write, kind="folder", binary=True, needs=("forecast", "packs"))
