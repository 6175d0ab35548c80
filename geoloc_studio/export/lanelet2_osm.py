"""Lanelet2 OSM: the mode layer as Autoware pose-estimator areas.

Autoware's ``pose_estimator_arbiter`` picks the localiser by the polygon the vehicle stands in:
closed ways tagged ``type=pose_estimator_specify`` with ``subtype`` ``eagleye`` (GNSS/INS) or
``yabloc`` (camera), and ``area=yes`` so that Lanelet2 loads them into its polygon layer.
Each area is the route between the stretch's chainages, widened by ``area_half_width_m`` to
each side with flat ends, so consecutive areas meet edge to edge. Nodes carry ``lat``/``lon``
(WGS84), ``ele`` and ``local_x``/``local_y`` in the map frame of ``map_projector_info.yaml``
(see :mod:`geoloc_studio.export.mapframe`); our own provenance tags start with ``geoloc:``.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from geoloc_studio.export.mapframe import MapFrame
from geoloc_studio.export.registry import Exporter
from geoloc_studio.export.wgs84 import to_lonlat

DEFAULT_HALF_WIDTH_M = 10.0


def area_rings(ctx, half_width_m: float) -> list[np.ndarray]:
    """Per stretch: the area's outer ring in the project CRS, (k, 2), not closed."""
    from shapely import LineString

    rings = []
    for st in ctx.stretches:
        line = LineString(ctx.route_piece(st.start_m, st.end_m))
        poly = line.buffer(half_width_m, cap_style="flat", join_style="round", quad_segs=4).simplify(0.02)
        if poly.geom_type == "MultiPolygon":  # only for a degenerate piece; keep the largest part
            poly = max(poly.geoms, key=lambda p: p.area)
        rings.append(np.asarray(poly.exterior.coords)[:-1, :2])
    return rings


def osm_document(ctx, frame: MapFrame, half_width_m: float, id_start: int = 1) -> tuple[str, int]:
    """The OSM XML text and the number of areas."""
    next_id = id_start
    nodes, ways = [], []
    project = ctx.project.model.name
    for st, ring in zip(ctx.stretches, area_rings(ctx, half_width_m)):
        chainage = ctx.chainage_of(ring)
        ele = ctx.ground_at(chainage) + frame.height_offset_m
        local = frame.from_project(ring)
        lonlat = to_lonlat(ctx.crs, ring)
        ids = []
        for (lon, lat), (lx, ly), z in zip(lonlat, local, ele):
            nodes.append(f'  <node id="{next_id}" visible="true" version="1" lat="{lat:.10f}" lon="{lon:.10f}">'
                         f'<tag k="ele" v="{z:.3f}"/><tag k="local_x" v="{lx:.4f}"/><tag k="local_y" v="{ly:.4f}"/>'
                         "</node>")
            ids.append(next_id)
            next_id += 1
        tags = {"type": "pose_estimator_specify", "subtype": st.estimator, "area": "yes",
                "geoloc:project": project, "geoloc:stretch": st.id, "geoloc:kind": st.kind, "geoloc:mode": st.mode,
                "geoloc:source": st.source, "geoloc:start_m": f"{st.start_m:.2f}", "geoloc:end_m": f"{st.end_m:.2f}",
                "geoloc:availability": "" if np.isnan(st.availability) else f"{st.availability:.4f}",
                "geoloc:min_usable": str(st.min_usable), "geoloc:crs": ctx.crs}
        if st.pack is not None:
            tags["geoloc:map_pack"] = st.pack.path
            tags["geoloc:map_pack_status"] = st.pack.status
            if st.pack.manifest_sha256:
                tags["geoloc:map_pack_manifest_sha256"] = st.pack.manifest_sha256
        if st.qa_verdict:
            tags["geoloc:qa_verdict"] = st.qa_verdict
        refs = "".join(f'<nd ref="{i}"/>' for i in ids + ids[:1])
        tag_xml = "".join(f"<tag k={quoteattr(k)} v={quoteattr(v)}/>" for k, v in tags.items() if v != "")
        ways.append(f'  <way id="{next_id}" visible="true" version="1">{refs}{tag_xml}</way>')
        next_id += 1
    comment = (f"<!-- local_x/local_y: {frame.projector} map frame, origin {frame.origin_lat_deg:.7f}, "
               f"{frame.origin_lon_deg:.7f} (map_projector_info.yaml); ele: "
               f"{'ellipsoidal (WGS84)' if frame.projector != 'Local' else 'the project heights'} -->")
    text = (f'<?xml version="1.0" encoding="UTF-8"?>\n{comment}\n<osm version="0.6" generator="geoloc-studio">\n'
            + "\n".join(nodes + ways) + "\n</osm>\n")
    return text, len(ways)


def _frame(ctx, options: dict) -> MapFrame:
    return MapFrame.for_project(ctx, options.get("projector") or "LocalCartesianUTM")


def write(ctx, out, options: dict) -> list[str]:
    frame = _frame(ctx, options)
    half = float(options.get("area_half_width_m") or DEFAULT_HALF_WIDTH_M)
    text, n = osm_document(ctx, frame, half, int(options.get("id_start") or 1))
    out.write(text)
    visual = sum(1 for s in ctx.stretches if s.mode == "visual")
    return [f"Lanelet2 OSM: {n} pose_estimator_specify areas ({visual} yabloc, {n - visual} eagleye), "
            f"{2 * half:g} m wide; local_x/local_y in {frame.projector} about "
            f"{frame.origin_lat_deg:.7f}, {frame.origin_lon_deg:.7f}"]


EXPORTER = Exporter(name="lanelet2", description="Lanelet2 OSM: Autoware pose_estimator_specify areas",
                    write=write, suffix=".osm")
