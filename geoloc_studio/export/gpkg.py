"""GeoPackage: the mode layer and the evidence behind it, styled so QGIS opens it green/red.

Layers (project CRS, registered in ``gpkg_spatial_ref_sys``): ``route_modes``, ``samples``,
``map_coverage``, ``drives``; plus QGIS's ``layer_styles`` table with one default QML style per
layer (QGIS applies a ``useAsDefault`` style when the layer is added).
"""

from __future__ import annotations

import datetime as dt
import shutil
import sqlite3
import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from geoloc_studio.export import layers
from geoloc_studio.export.registry import Exporter

LAYERS = ("route_modes", "samples", "map_coverage", "drives")
_GEOMETRY = {"route_modes": "LineString", "samples": "Point", "map_coverage": "MultiPolygon", "drives": "LineString"}
_DRIVE_COLOURS = {"GBAS/RTK": (26, 150, 65), "SBAS/float": (253, 174, 97), "fix": (244, 109, 67),
                  "no fix": (120, 120, 120)}


def write(ctx, out, options: dict) -> list[str]:
    import geopandas as gpd
    import pandas as pd

    built = {"route_modes": layers.route_modes(ctx), "samples": layers.samples(ctx),
             "map_coverage": layers.map_coverage(ctx), "drives": layers.drives(ctx)}
    tmpdir = Path(tempfile.mkdtemp(prefix="geoloc-gpkg-"))
    try:
        path = tmpdir / "export.gpkg"
        for name in LAYERS:
            geoms, rows = built[name]
            frame = gpd.GeoDataFrame(pd.DataFrame(rows), geometry=geoms, crs=ctx.crs) if rows else \
                gpd.GeoDataFrame({"geometry": []}, geometry="geometry", crs=ctx.crs)
            frame.to_file(path, layer=name, driver="GPKG", engine="pyogrio", geometry_type=_GEOMETRY[name])
        _add_styles(path, ctx)
        with open(path, "rb") as f:
            shutil.copyfileobj(f, out)
        size = path.stat().st_size
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    counts = ", ".join(f"{name} {len(built[name][1])}" for name in LAYERS)
    return [f"GeoPackage in {ctx.crs}: {counts} features; QGIS styles in layer_styles ({size / 1e3:.0f} kB)"]


# -- QGIS styles ------------------------------------------------------------------------------
def _rgba(rgb: tuple[int, int, int], alpha: int = 255) -> str:
    return f"{rgb[0]},{rgb[1]},{rgb[2]},{alpha}"


def _line_symbol(key: str, rgb, width_mm: float) -> str:
    return (f'<symbol type="line" name="{key}" alpha="1" clip_to_extent="1" force_rhr="0">'
            f'<layer class="SimpleLine" enabled="1" locked="0" pass="0"><Option type="Map">'
            f'<Option name="line_color" type="QString" value="{_rgba(rgb)}"/>'
            f'<Option name="line_width" type="QString" value="{width_mm}"/>'
            f'<Option name="line_width_unit" type="QString" value="MM"/>'
            f'<Option name="capstyle" type="QString" value="round"/>'
            f'<Option name="joinstyle" type="QString" value="round"/></Option></layer></symbol>')


def _marker_symbol(key: str, rgb, size_mm: float) -> str:
    return (f'<symbol type="marker" name="{key}" alpha="1" clip_to_extent="1" force_rhr="0">'
            f'<layer class="SimpleMarker" enabled="1" locked="0" pass="0"><Option type="Map">'
            f'<Option name="name" type="QString" value="circle"/>'
            f'<Option name="color" type="QString" value="{_rgba(rgb)}"/>'
            f'<Option name="outline_style" type="QString" value="no"/>'
            f'<Option name="size" type="QString" value="{size_mm}"/>'
            f'<Option name="size_unit" type="QString" value="MM"/></Option></layer></symbol>')


def _fill_symbol(key: str, rgb, alpha: int) -> str:
    return (f'<symbol type="fill" name="{key}" alpha="1" clip_to_extent="1" force_rhr="0">'
            f'<layer class="SimpleFill" enabled="1" locked="0" pass="0"><Option type="Map">'
            f'<Option name="color" type="QString" value="{_rgba(rgb, alpha)}"/>'
            f'<Option name="outline_color" type="QString" value="{_rgba(rgb)}"/>'
            f'<Option name="outline_width" type="QString" value="0.3"/>'
            f'<Option name="outline_width_unit" type="QString" value="MM"/>'
            f'<Option name="style" type="QString" value="solid"/></Option></layer></symbol>')


def _categorized(attr: str, categories: list[tuple[str, str, str]]) -> str:
    """``categories``: (value, label, symbol xml named by its index)."""
    cats = "".join(f'<category value={quoteattr(v)} symbol="{i}" label={quoteattr(label)} render="true"/>'
                   for i, (v, label, _) in enumerate(categories))
    symbols = "".join(sym for _, _, sym in categories)
    return (f'<renderer-v2 type="categorizedSymbol" attr={quoteattr(attr)} symbollevels="0" enableorderby="0" '
            f'forceraster="0"><categories>{cats}</categories><symbols>{symbols}</symbols></renderer-v2>')


def _single(symbol: str) -> str:
    return (f'<renderer-v2 type="singleSymbol" symbollevels="0" enableorderby="0" forceraster="0">'
            f'<symbols>{symbol}</symbols></renderer-v2>')


def _qml(renderer: str, label_field: str | None = None) -> str:
    labels = ""
    if label_field:
        labels = (f'<labeling type="simple"><settings calloutType="simple"><text-style fieldName={quoteattr(label_field)} '
                  f'fontSize="9" textColor="0,0,0,255"/><placement placement="2"/></settings></labeling>')
    return ("<!DOCTYPE qgis PUBLIC 'http://mrcc.com/qgis.dtd' 'SYSTEM'>\n"
            f'<qgis version="3.28.0" styleCategories="Symbology|Labeling">{renderer}{labels}</qgis>\n')


def _by_mode(symbol, size_mm: float, labels: dict[str, str]) -> str:
    """Green GNSS, red visual: the one colour rule of every layer split by ``mode``."""
    return _categorized("mode", [(mode, labels[mode], symbol(str(i), layers.MODE_COLOURS[mode], size_mm))
                                 for i, mode in enumerate(("gnss", "visual"))])


def styles() -> dict[str, str]:
    """The default QML of every layer."""
    return {
        "route_modes": _qml(_by_mode(_line_symbol, 1.4, layers.MODE_LABELS), label_field="id"),
        "samples": _qml(_by_mode(_marker_symbol, 1.2, {"gnss": "sample on a GNSS stretch",
                                                       "visual": "sample on a visual segment"})),
        "map_coverage": _qml(_single(_fill_symbol("0", layers.MODE_COLOURS["visual"], 70))),
        "drives": _qml(_categorized("status_name", [
            (name, f"drive fix: {name}", _line_symbol(str(i), rgb, 0.5)) for i, (name, rgb) in enumerate(_DRIVE_COLOURS.items())])),
    }


def _add_styles(path: Path, ctx) -> None:
    """Create QGIS's ``layer_styles`` table (registered as an attributes table) with one default row per layer."""
    now = dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.000Z")
    con = sqlite3.connect(path)
    try:
        geom_col = dict(con.execute("SELECT table_name, column_name FROM gpkg_geometry_columns").fetchall())
        con.execute("""CREATE TABLE layer_styles (
            id INTEGER PRIMARY KEY AUTOINCREMENT, f_table_catalog TEXT(256), f_table_schema TEXT(256),
            f_table_name TEXT(256), f_geometry_column TEXT(256), styleName TEXT(30), styleQML TEXT,
            styleSLD TEXT, useAsDefault BOOLEAN, description TEXT, owner TEXT(30), ui TEXT(30), update_time DATETIME)""")
        for name, qml in styles().items():
            con.execute("INSERT INTO layer_styles (f_table_catalog, f_table_schema, f_table_name, f_geometry_column, "
                        "styleName, styleQML, styleSLD, useAsDefault, description, owner, ui, update_time) "
                        "VALUES ('', '', ?, ?, ?, ?, '', 1, ?, '', '', ?)",
                        (name, geom_col.get(name, "geom"), f"geoloc-studio {name}", qml,
                         f"{ctx.project.model.name}: default style written by geoloc-studio export", now))
        con.execute("INSERT INTO gpkg_contents (table_name, data_type, identifier, description, last_change) "
                    "VALUES ('layer_styles', 'attributes', 'layer_styles', 'QGIS layer styles', ?)", (now,))
        con.commit()
    finally:
        con.close()


EXPORTER = Exporter(name="gpkg", description="GeoPackage: route_modes, samples, map_coverage, drives; QGIS styles",
                    write=write, suffix=".gpkg", binary=True, needs=("forecast",))
