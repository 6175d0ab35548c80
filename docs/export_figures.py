"""Draw an exported GeoPackage the way a GIS shows it, from the file alone (QGIS is not installed).

    .venv/bin/python docs/export_figures.py EXPORT.gpkg OUT.png [--dsm DSM.tif] [--window XMIN YMIN XMAX YMAX]

Every colour comes from the QML styles in the GeoPackage's ``layer_styles`` table (the ones QGIS
applies by default), every geometry from its layers, read with pyogrio; the optional DSM is drawn
as a hillshade underneath, as a GIS user would put a basemap.
"""

from __future__ import annotations

import argparse
import sqlite3
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np


def qml_colours(gpkg: Path) -> dict[str, dict[str, tuple]]:
    """Per layer: category value -> (RGBA 0..1, width or size in mm) from its default QML."""
    con = sqlite3.connect(gpkg)
    rows = con.execute("SELECT f_table_name, styleQML FROM layer_styles WHERE useAsDefault = 1").fetchall()
    con.close()
    out = {}
    for layer, qml in rows:
        root = ET.fromstring(qml.split("\n", 1)[1])
        renderer = root.find("renderer-v2")
        symbols = {s.get("name"): s for s in renderer.iter("symbol")}
        cats = {}
        pairs = [(c.get("value"), c.get("symbol")) for c in renderer.iter("category")] or [(None, "0")]
        for value, key in pairs:
            opts = {o.get("name"): o.get("value") for o in symbols[key].iter("Option")}
            rgba = opts.get("line_color") or opts.get("color")
            size = float(opts.get("line_width") or opts.get("size") or opts.get("outline_width") or 0.5)
            cats[value] = (tuple(int(v) / 255 for v in rgba.split(",")), size)
        out[layer] = {"attr": renderer.get("attr"), "cats": cats}
    return out


def hillshade(dsm: Path, window: tuple | None):
    import rasterio
    from rasterio.windows import from_bounds

    with rasterio.open(dsm) as src:
        win = from_bounds(*window, src.transform) if window else None
        z = src.read(1, window=win, masked=True).filled(np.nan)
        tr = src.window_transform(win) if win else src.transform
    gy, gx = np.gradient(z, -tr.e, tr.a)
    az, alt = np.radians(315), np.radians(45)
    slope = np.arctan(np.hypot(gx, gy))
    aspect = np.arctan2(-gx, gy)
    shade = np.sin(alt) * np.cos(slope) + np.cos(alt) * np.sin(slope) * np.cos(az - aspect)
    extent = (tr.c, tr.c + tr.a * z.shape[1], tr.f + tr.e * z.shape[0], tr.f)
    return np.clip(shade, 0, 1), extent


def draw(gpkg: Path, out: Path, dsm: Path | None = None, window: tuple | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pyogrio
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    styles = qml_colours(gpkg)
    layers = {name: pyogrio.read_dataframe(gpkg, layer=name) for name in ("route_modes", "samples", "map_coverage",
                                                                          "drives")}
    crs = pyogrio.read_info(gpkg, layer="route_modes")["crs"]
    mm = 72 / 25.4  # points per mm: QGIS widths are in mm
    fig, ax = plt.subplots(figsize=(10, 8), dpi=110)
    if dsm is not None:
        shade, extent = hillshade(dsm, window)
        ax.imshow(shade, cmap="Greys_r", extent=extent, vmin=-0.3, vmax=1.2, interpolation="bilinear", zorder=0)
    cov = layers["map_coverage"]
    if len(cov):
        rgba, width = styles["map_coverage"]["cats"][None]
        cov.plot(ax=ax, facecolor=rgba, edgecolor=rgba[:3], linewidth=width * mm, zorder=2)
    drv = layers["drives"]
    for value, (rgba, width) in styles["drives"]["cats"].items():
        part = drv[drv[styles["drives"]["attr"]] == value]
        if len(part):
            part.plot(ax=ax, color=rgba, linewidth=width * mm, zorder=4.5)
    modes = layers["route_modes"]
    for value, (rgba, width) in styles["route_modes"]["cats"].items():
        part = modes[modes["mode"] == value]
        if len(part):
            part.plot(ax=ax, color=rgba, linewidth=width * mm * 2.2, zorder=4, capstyle="round")
    smp = layers["samples"]
    for value, (rgba, size) in styles["samples"]["cats"].items():
        part = smp[smp["mode"] == value]
        if len(part):
            part.plot(ax=ax, color="white", markersize=(size * mm) ** 2 * 0.6, zorder=5, edgecolor=rgba, linewidth=0.6)
    for _, row in modes[modes["kind"] == "segment"].iterrows():
        mid = row.geometry.interpolate(0.5, normalized=True)
        status = row["map_pack_status"].split(":")[0] if row["map_pack_status"] else ""
        qa = row["qa_verdict"] or "no QA"
        ax.annotate(f"{row['id']}\npack: {status}\nQA: {qa}", (mid.x, mid.y), xytext=(12, 12), textcoords="offset points",
                    fontsize=8, bbox={"boxstyle": "round", "fc": "white", "ec": "0.5", "alpha": 0.9}, zorder=6,
                    arrowprops={"arrowstyle": "-", "color": "0.4"})
    if window:
        ax.set_xlim(window[0], window[2])
        ax.set_ylim(window[1], window[3])
    ax.set_aspect("equal")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.tick_params(labelsize=7)
    ax.set_xlabel(f"easting (m, {crs})", fontsize=8)
    ax.set_ylabel(f"northing (m, {crs})", fontsize=8)
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    bar = 10 ** np.floor(np.log10((x1 - x0) / 4))
    ax.plot([x0 + (x1 - x0) * 0.05, x0 + (x1 - x0) * 0.05 + bar], [y0 + (y1 - y0) * 0.04] * 2, color="k", lw=3)
    ax.text(x0 + (x1 - x0) * 0.05 + bar / 2, y0 + (y1 - y0) * 0.06, f"{bar:g} m", ha="center", fontsize=8)
    ax.annotate("N", xy=(0.96, 0.95), xytext=(0.96, 0.87), xycoords="axes fraction", ha="center", fontsize=10,
                arrowprops={"arrowstyle": "-|>", "color": "k"})
    handles = [Line2D([], [], color=rgba, lw=4, label=f"route_modes: {v}") for v, (rgba, _) in
               styles["route_modes"]["cats"].items()]
    handles += [Line2D([], [], color=rgba, lw=1.2, label=f"drives: {v}") for v, (rgba, _) in
                styles["drives"]["cats"].items() if (drv[styles["drives"]["attr"]] == v).any()]
    if len(cov):
        handles.append(Patch(facecolor=styles["map_coverage"]["cats"][None][0], label="map_coverage (5 m of a keyframe)"))
    ax.legend(handles=handles, loc="lower right", fontsize=7, framealpha=0.9)
    ax.set_title(f"{gpkg.name}: layers as styled by its layer_styles (QGIS defaults)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("gpkg", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--dsm", type=Path)
    p.add_argument("--window", type=float, nargs=4, metavar=("XMIN", "YMIN", "XMAX", "YMAX"))
    a = p.parse_args()
    draw(a.gpkg, a.out, a.dsm, tuple(a.window) if a.window else None)


if __name__ == "__main__":
    main()
