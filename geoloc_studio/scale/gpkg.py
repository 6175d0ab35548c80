"""GeoPackages with a QGIS style per layer (QGIS reads a GeoPackage's ``layer_styles`` table)."""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np


@dataclass
class GpkgLayer:
    name: str
    wkb: list | np.ndarray
    rows: list[dict]
    fields: list[str]
    geometry_type: str
    qml: str = ""
    columns: list[np.ndarray] | None = None  # the fields' values as arrays, instead of ``rows``


def _line_symbol(name: str, rgba: str, width_mm: float) -> str:
    return (f'<symbol type="line" name="{name}" alpha="1" clip_to_extent="1" force_rhr="0">'
            f'<layer class="SimpleLine" enabled="1" locked="0" pass="0"><Option type="Map">'
            f'<Option type="QString" name="line_color" value="{rgba}"/>'
            f'<Option type="QString" name="line_width" value="{width_mm}"/>'
            f'<Option type="QString" name="line_width_unit" value="MM"/>'
            f'<Option type="QString" name="capstyle" value="round"/>'
            f'</Option></layer></symbol>')


_HEAD = "<!DOCTYPE qgis PUBLIC 'http://mrcc.com/qgis.dtd' 'SYSTEM'>\n<qgis version=\"3.28.0\" styleCategories=\"Symbology\">"

#: Edges coloured by mode: GNSS holds (green), visual all along (red), partly visual (orange).
EDGES_QML = (
    f'{_HEAD}<renderer-v2 type="categorizedSymbol" attr="mode" forceraster="0" symbollevels="0" enableorderby="0">'
    '<categories>'
    '<category value="gnss" symbol="0" label="GNSS (RTK) all along" render="true"/>'
    '<category value="mixed" symbol="1" label="partly visual localisation" render="true"/>'
    '<category value="visual" symbol="2" label="visual localisation all along" render="true"/>'
    '</categories><symbols>'
    + _line_symbol("0", "26,150,65,255", 0.6) + _line_symbol("1", "253,174,97,255", 0.9)
    + _line_symbol("2", "215,25,28,255", 0.9)
    + '</symbols></renderer-v2></qgis>')

#: The stretches to map visually, drawn wide over the edges.
SEGMENTS_QML = (f'{_HEAD}<renderer-v2 type="singleSymbol" forceraster="0" symbollevels="0" enableorderby="0">'
                '<symbols>' + _line_symbol("0", "215,25,28,200", 1.8) + '</symbols></renderer-v2></qgis>')


def _columns(rows: list[dict], fields: list[str]) -> list[np.ndarray]:
    out = []
    for f in fields:
        values = [r.get(f) for r in rows]
        if values and all(isinstance(v, (bool, np.bool_)) for v in values):
            out.append(np.array(values, dtype=np.int8))
        elif values and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in values):
            out.append(np.array(values, dtype=np.int64))
        elif values and all(isinstance(v, (int, float, np.floating, np.integer)) for v in values):
            out.append(np.array(values, dtype=np.float64))
        else:
            out.append(np.array(["" if v is None else str(v) for v in values], dtype=object))
    return out


def write_gpkg(path: str | Path, layers, crs) -> None:
    """Write every layer (and its QML as the default style) into one new GeoPackage, atomically.

    ``layers`` may be any iterable; a layer named again appends its features to the one before,
    so a large layer can come in batches (its style on the first)."""
    import pyogrio.raw

    from geoloc_studio.fsutil import atomic_path

    with atomic_path(path) as tmp:
        styled = []
        for k, layer in enumerate(layers):
            pyogrio.raw.write(tmp, np.array(layer.wkb, dtype=object),
                              layer.columns if layer.columns is not None else _columns(layer.rows, layer.fields),
                              layer.fields, layer=layer.name, driver="GPKG", geometry_type=layer.geometry_type,
                              crs=crs.to_wkt(), append=k > 0)
            if layer.qml:  # without the features: a batch's memory goes with the batch
                styled.append(GpkgLayer(layer.name, [], [], [], layer.geometry_type, layer.qml))
        _styles(tmp, styled)


def _styles(path: Path, layers: list[GpkgLayer]) -> None:
    con = sqlite3.connect(path)
    try:
        con.execute("""CREATE TABLE IF NOT EXISTS layer_styles (id INTEGER PRIMARY KEY AUTOINCREMENT,
            f_table_catalog TEXT, f_table_schema TEXT, f_table_name TEXT, f_geometry_column TEXT, styleName TEXT,
            styleQML TEXT, styleSLD TEXT, useAsDefault BOOLEAN, description TEXT, owner TEXT, ui TEXT,
            update_time DATETIME)""")
        now = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S")
        for layer in layers:
            geom = con.execute("SELECT column_name FROM gpkg_geometry_columns WHERE table_name = ?",
                               (layer.name,)).fetchone()
            con.execute("INSERT INTO layer_styles (f_table_catalog, f_table_schema, f_table_name, f_geometry_column, "
                        "styleName, styleQML, styleSLD, useAsDefault, description, owner, ui, update_time) "
                        "VALUES ('', '', ?, ?, ?, ?, '', 1, 'geoloc-studio', '', '', ?)",
                        (layer.name, geom[0] if geom else "geom", layer.name, layer.qml, now))
        # Registered as an attributes table so that GDAL lists the GeoPackage as valid.
        con.execute("INSERT OR IGNORE INTO gpkg_contents (table_name, data_type, identifier) "
                    "VALUES ('layer_styles', 'attributes', 'layer_styles')")
        con.commit()
    finally:
        con.close()
