"""The small street projects of the mapping tests and of docs/qa_street_project.py: one writer for
their ``project.toml`` and ``route.geojson`` (a straight route, one visual segment, a mapping and a
QA drive) and one for their drives (ROS 2 MCAP with a CameraInfo, JPEG frames and NavSatFix
messages, and the QA drive's ground-truth CSV).

The frames and fixes come from the caller (the tests' open3d street renders them); this module
only puts them on disk, so both users write byte-for-byte the same kind of project.
"""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path

import numpy as np


def _toml_value(value) -> str:
    """A TOML literal for the few kinds the project file takes here (UTC datetimes bare, as TOML writes them)."""
    if isinstance(value, datetime):
        return value.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return str(value)


def write_street_project(root: Path, *, name: str, crs: str, route_xy_m, segment: dict, elements: list[str],
                         forecast: dict, description: str | None = None) -> None:
    """``route.geojson`` (a LineString in ``crs``) and ``project.toml`` with ``dsm.tif``, the
    element sets, drives ``mapping`` and ``qa`` (``drives/<name>.mcap``), the ``[forecast]``
    settings given and one visual segment (``segment``: id, start_m, end_m, optional source)."""
    root = Path(root)
    epsg = crs.split(":")[1]
    (root / "route.geojson").write_text(json.dumps({
        "type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": f"urn:ogc:def:crs:EPSG::{epsg}"}},
        "features": [{"type": "Feature", "properties": {},
                      "geometry": {"type": "LineString", "coordinates": np.asarray(route_xy_m, float).tolist()}}]}))
    lines = ["schema_version = 1", f"name = {json.dumps(name)}"]
    if description:
        lines.append(f"description = {json.dumps(description)}")
    lines += [f"crs = {json.dumps(crs)}", "", "[inputs]", 'dsm = ["dsm.tif"]', f"elements = {_toml_value(elements)}",
              "", "[inputs.route]", 'path = "route.geojson"']
    for drive in ("mapping", "qa"):
        lines += ["", "[[inputs.drives]]", f'name = "{drive}"', f'path = "drives/{drive}.mcap"']
    lines += ["", "[forecast]", *(f"{k} = {_toml_value(v)}" for k, v in forecast.items())]
    lines += ["", "[[segments]]", f"id = {json.dumps(segment['id'])}", f"start_m = {segment['start_m']}",
              f"end_m = {segment['end_m']}", 'mode = "visual"']
    if segment.get("source"):
        lines.append(f"source = {json.dumps(segment['source'])}")
    (root / "project.toml").write_text("\n".join(lines) + "\n")


def write_street_drive(path: Path, frames, fixes, camera, crs: str, shift_s: float = 0.0,
                       move_xy_m=(0.0, 0.0), truth=None) -> None:
    """A drive as ROS 2 MCAP: ``frames`` (``stamp_s``, RGB ``data``) as JPEG CompressedImage,
    ``fixes`` (``x_m``, ``y_m``, ``z_m``, ``status``, ``sigma_h_m``, ``sigma_v_m`` in ``crs``) as
    NavSatFix, each pair at the frame's stamp; stamps moved by ``shift_s``, positions by
    ``move_xy_m``. ``truth`` rows (t_s, x_m, y_m, z_m) go to ``<stem>.gt.csv`` beside it."""
    import cv2
    from pyproj import Transformer

    from geoloc_studio.drives.write import DriveWriter

    to_wgs = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    k = np.array([[camera.fx_px, 0, camera.cx_px], [0, camera.fy_px, camera.cy_px], [0, 0, 1]])
    dx, dy = float(move_xy_m[0]), float(move_xy_m[1])
    with DriveWriter(path) as w:
        w.camera_info(int((frames[0].stamp_s + shift_s) * 1e9), k, camera.width_px, camera.height_px, D=(0, 0, 0, 0, 0))
        for fr, fx in zip(frames, fixes):
            t_ns = int(round((fr.stamp_s + shift_s) * 1e9))
            _, buf = cv2.imencode(".jpg", fr.data[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 92])
            w.compressed_image(t_ns, buf.tobytes())
            lon, lat = to_wgs.transform(fx.x_m + dx, fx.y_m + dy)
            var_h, var_v = fx.sigma_h_m ** 2, fx.sigma_v_m ** 2
            w.navsat_fix(t_ns, lat, lon, fx.z_m, fx.status, [var_h, 0, 0, 0, var_h, 0, 0, 0, var_v])
    if truth is not None:
        rows = ["t_s,x_m,y_m,z_m"] + [f"{t + shift_s:.6f},{x + dx:.4f},{y + dy:.4f},{z:.4f}" for t, x, y, z in truth]
        Path(path).with_suffix(".gt.csv").write_text("\n".join(rows) + "\n")
