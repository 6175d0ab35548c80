"""KML 2.2: the mode layer as styled lines (green RTK-GNSS, red visual) with every attribute in
ExtendedData, and the map coverage as translucent polygons."""

from __future__ import annotations

from xml.sax.saxutils import escape

import numpy as np

from geoloc_studio.export import layers
from geoloc_studio.export.registry import Exporter
from geoloc_studio.export.wgs84 import to_lonlat


def _kml_colour(rgb: tuple[int, int, int], alpha: int = 255) -> str:
    return f"{alpha:02x}{rgb[2]:02x}{rgb[1]:02x}{rgb[0]:02x}"  # KML is aabbggrr


def _coords(ctx, xy_m) -> str:
    return " ".join(f"{lon:.7f},{lat:.7f}" for lon, lat in to_lonlat(ctx.crs, np.asarray(xy_m)[:, :2]))


def _data(row: dict) -> str:
    return "<ExtendedData>" + "".join(
        f'<Data name="{escape(k)}"><value>{escape("" if v is None else str(v))}</value></Data>' for k, v in row.items()
    ) + "</ExtendedData>"


def write(ctx, out, options: dict) -> list[str]:
    parts = ['<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2"><Document>',
             f"<name>{escape(ctx.project.model.name)}: localisation modes</name>"]
    for mode, rgb in layers.MODE_COLOURS.items():
        parts.append(f'<Style id="mode-{mode}"><LineStyle><color>{_kml_colour(rgb)}</color><width>5</width>'
                     f"</LineStyle></Style>")
    parts.append(f'<Style id="coverage"><LineStyle><color>{_kml_colour(layers.MODE_COLOURS["visual"])}</color>'
                 f'<width>1</width></LineStyle><PolyStyle><color>{_kml_colour(layers.MODE_COLOURS["visual"], 80)}'
                 f"</color></PolyStyle></Style>")
    parts.append("<Folder><name>route_modes</name>")
    geoms, rows = layers.route_modes(ctx)
    for geom, row in zip(geoms, rows):
        label = f"{row['id']} ({layers.MODE_LABELS[row['mode']]}, {row['start_m']:g}-{row['end_m']:g} m)"
        parts.append(f"<Placemark><name>{escape(label)}</name><styleUrl>#mode-{row['mode']}</styleUrl>{_data(row)}"
                     f"<LineString><tessellate>1</tessellate><coordinates>{_coords(ctx, np.asarray(geom.coords))}"
                     f"</coordinates></LineString></Placemark>")
    parts.append("</Folder><Folder><name>map_coverage</name>")
    cgeoms, crows = layers.map_coverage(ctx)
    for geom, row in zip(cgeoms, crows):
        polys = "".join(
            "<Polygon><outerBoundaryIs><LinearRing><coordinates>"
            f"{_coords(ctx, np.asarray(p.exterior.coords))}</coordinates></LinearRing></outerBoundaryIs>"
            + "".join(f"<innerBoundaryIs><LinearRing><coordinates>{_coords(ctx, np.asarray(r.coords))}"
                      f"</coordinates></LinearRing></innerBoundaryIs>" for r in p.interiors)
            + "</Polygon>" for p in geom.geoms)
        parts.append(f"<Placemark><name>{escape(row['segment'])} map coverage</name><styleUrl>#coverage</styleUrl>"
                     f"{_data(row)}<MultiGeometry>{polys}</MultiGeometry></Placemark>")
    parts.append("</Folder></Document></kml>\n")
    out.write("".join(parts))
    return [f"KML: {len(rows)} styled mode lines, {len(crows)} coverage polygons"]


EXPORTER = Exporter(name="kml", description="KML: styled mode lines + map coverage", write=write, suffix=".kml")
