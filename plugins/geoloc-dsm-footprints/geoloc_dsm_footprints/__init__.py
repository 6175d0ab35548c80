"""A DSM from building footprints: each polygon extruded to its height on a chosen grid.

For cities without LiDAR. Heights come from the footprint's attributes, in order: ``height``
(metres; OSM values such as ``"12"``, ``"12 m"``, ``"12;14"`` are read as their first number),
``building:levels`` (or ``levels``) times ``level_height_m`` plus ``roof_levels`` the same way,
else ``default_height_m``. OSM extracts (``.osm.pbf`` / ``.osm``) are read by GDAL's OSM driver
(layer ``multipolygons``, the extra tags from its ``other_tags`` column). The ground is flat at
``ground_m`` or a DTM resampled onto the grid (bilinear); a building's top is ground + height at
each cell. Cells are filled where their centre is inside a footprint; overlapping footprints
keep the tallest.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pyproj import CRS, Transformer

__all__ = ["FootprintStats", "build_dsm", "extrude", "read_footprints", "write_geotiff"]

_NUMBER = re.compile(r"[-+]?\d+(?:[.,]\d+)?")
_FEET = re.compile(r"(ft|feet|')", re.IGNORECASE)
_HSTORE = re.compile(r'"((?:[^"\\]|\\.)*)"=>"((?:[^"\\]|\\.)*)"')


class FootprintError(ValueError):
    """A footprint file the plugin cannot use; the message names the file."""


@dataclass
class FootprintStats:
    """Where the heights came from: counts of footprints by source."""

    footprints: int = 0
    from_height: int = 0
    from_levels: int = 0
    from_default: int = 0
    skipped: dict[str, int] = field(default_factory=dict)

    def summary(self) -> str:
        skipped = ", ".join(f"{n} {why}" for why, n in self.skipped.items())
        return (f"{self.footprints} footprints: {self.from_height} with height, {self.from_levels} from levels, "
                f"{self.from_default} default" + (f"; skipped {skipped}" if skipped else ""))


def parse_height_m(text) -> float | None:
    """Metres from an OSM-style height value, None if it holds no positive number."""
    if text is None:
        return None
    if isinstance(text, (int, float)):
        value = float(text)
    else:
        m = _NUMBER.search(str(text))
        if m is None:
            return None
        value = float(m.group().replace(",", "."))
        if _FEET.search(str(text)):
            value *= 0.3048
    return value if math.isfinite(value) and value > 0 else None


def _tags(row: dict) -> dict:
    tags = {k: v for k, v in row.items() if v not in (None, "") and k != "other_tags"}
    other = row.get("other_tags")
    if other:
        tags.update(dict(_HSTORE.findall(str(other))))
    return tags


def footprint_height_m(tags: dict, level_height_m: float, default_height_m: float) -> tuple[float, str]:
    """(height, source) of one footprint from its attributes: ``height``, levels, or the default."""
    h = parse_height_m(tags.get("height"))
    if h is not None:
        return h, "height"
    levels = parse_height_m(tags.get("building:levels", tags.get("levels")))
    if levels is not None:
        roof = parse_height_m(tags.get("roof:levels")) or 0.0
        return (levels + roof) * level_height_m, "levels"
    return default_height_m, "default"


def read_footprints(path: str | Path, layer: str | None = None, stats: FootprintStats | None = None):
    """(shapely polygons, attribute dicts, CRS) of the polygon features of ``path``."""
    import pyogrio
    import shapely

    path = Path(path)
    if not path.exists():
        raise FootprintError(f"{path}: footprint file not found")
    osm = path.name.lower().endswith((".osm.pbf", ".osm"))
    if osm and layer is None:
        layer = "multipolygons"
    try:
        with warnings.catch_warnings():  # unclosed rings of ways cut at an extract's edge: dropped below
            warnings.simplefilter("ignore", RuntimeWarning)
            meta, _, wkb, columns = pyogrio.raw.read(path, layer=layer)
    except Exception as exc:  # noqa: BLE001 - GDAL's message says what is wrong with the file
        raise FootprintError(f"{path}: cannot read footprints ({exc})") from None
    geoms = shapely.from_wkb(wkb, on_invalid="ignore")
    names = list(meta["fields"])
    rows = [dict(zip(names, values)) for values in zip(*columns)] if names else [{} for _ in geoms]
    crs = CRS.from_user_input(meta["crs"]) if meta.get("crs") else CRS.from_epsg(4326) if osm else None
    if crs is None:
        raise FootprintError(f"{path}: the file has no CRS; footprints need one")
    if osm:  # the multipolygons layer also holds land use, parks...: keep the buildings
        wanted = [i for i in range(len(geoms)) if rows[i].get("building") not in (None, "", "no")]
    else:
        wanted = range(len(geoms))
    keep = []
    for i in wanted:
        g = geoms[i]
        if g is None or shapely.get_type_id(g) not in (3, 6):
            continue
        if not shapely.is_valid(g):  # self-touching rings are common in OSM: keep their polygonal part
            g = shapely.make_valid(g)
            polys = [p for p in getattr(g, "geoms", [g]) if shapely.get_type_id(p) in (3, 6)]
            g = shapely.union_all(polys) if polys else None
        if g is not None and g.area > 0:
            geoms[i] = g
            keep.append(i)
    if stats is not None and len(keep) < len(wanted):
        stats.skipped["without a valid polygon"] = len(wanted) - len(keep)
    return [geoms[i] for i in keep], [_tags(rows[i]) for i in keep], crs


def extrude(polygons, heights_m, transform, shape, ground_m) -> np.ndarray:
    """(rows, cols) float32 surface: ``ground_m`` (scalar or grid) plus the tallest footprint over
    each cell centre."""
    from rasterio import features

    order = np.argsort(heights_m, kind="stable")  # later shapes overwrite: the tallest is burnt last
    pairs = [(polygons[i], float(heights_m[i])) for i in order]
    extra = np.zeros(shape, np.float32)
    if pairs:
        extra = features.rasterize(pairs, out_shape=shape, transform=transform, fill=0.0, dtype="float32")
    return (np.asarray(ground_m, dtype=np.float32) + extra).astype(np.float32)


def _ground_on_grid(dtm: str | Path, transform, shape, crs) -> np.ndarray:
    import rasterio
    from rasterio.warp import Resampling, reproject

    out = np.full(shape, np.nan, np.float32)
    with rasterio.open(dtm) as src:
        reproject(rasterio.band(src, 1), out, dst_transform=transform, dst_crs=crs, dst_nodata=np.nan,
                  resampling=Resampling.bilinear)
    return out


def build_dsm(path: str | Path, *, crs=None, cell_m: float = 1.0, bounds=None, ground_m: float = 0.0,
              dtm: str | Path | None = None, level_height_m: float = 3.0, default_height_m: float = 6.0,
              pad_m: float = 0.0, layer: str | None = None, stats: FootprintStats | None = None):
    """The DSM of the footprints in ``path``: ``(z_m float32 (rows, cols), transform, crs)``.

    The grid is ``cell_m`` square cells in ``crs`` (default: the file's own CRS, which must be
    projected) over ``bounds`` = (xmin, ymin, xmax, ymax), default the footprints' extent grown
    by ``pad_m`` and snapped outwards to whole cells. The geoloc_studio ``dsm_sources`` entry
    point ``footprints``.
    """
    import shapely
    from rasterio.transform import from_origin

    stats = stats if stats is not None else FootprintStats()
    polygons, tags, src_crs = read_footprints(path, layer, stats)
    target = CRS.from_user_input(crs) if crs is not None else src_crs
    if not target.is_projected:
        raise FootprintError(f"{path}: {target.name} is not projected; give a metric crs for the DSM grid")
    if not (cell_m > 0 and math.isfinite(cell_m)):
        raise FootprintError(f"cell_m must be > 0, not {cell_m}")
    if src_crs != target:
        tr = Transformer.from_crs(src_crs, target, always_xy=True)
        polygons = [shapely.transform(g, lambda xy: np.column_stack(tr.transform(xy[:, 0], xy[:, 1]))) for g in polygons]
    heights = []
    for t in tags:
        h, source = footprint_height_m(t, level_height_m, default_height_m)
        heights.append(h)
        setattr(stats, f"from_{source}", getattr(stats, f"from_{source}") + 1)
    stats.footprints = len(polygons)
    if bounds is None:
        if not polygons:
            raise FootprintError(f"{path}: no building footprints (polygons) to extrude")
        xmin, ymin, xmax, ymax = shapely.total_bounds(polygons)
        bounds = (xmin - pad_m, ymin - pad_m, xmax + pad_m, ymax + pad_m)
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    if not (xmax > xmin and ymax > ymin):
        raise FootprintError(f"bounds {bounds} are empty")
    xmin, ymin = math.floor(xmin / cell_m) * cell_m, math.floor(ymin / cell_m) * cell_m
    cols, rows = math.ceil((xmax - xmin) / cell_m - 1e-9), math.ceil((ymax - ymin) / cell_m - 1e-9)
    if rows * cols > 400_000_000:
        raise FootprintError(f"a {cols} x {rows} grid is too large; use a coarser cell_m or smaller bounds")
    transform = from_origin(xmin, ymin + rows * cell_m, cell_m, cell_m)
    ground = _ground_on_grid(dtm, transform, (rows, cols), target) if dtm else float(ground_m)
    return extrude(polygons, np.array(heights), transform, (rows, cols), ground), transform, target


def write_geotiff(path: str | Path, z_m: np.ndarray, transform, crs) -> None:
    """Write a tiled, compressed float32 GeoTIFF (nodata nan) via a temp file and a rename.

    Refuses to replace anything that is not a regular file (a device, a FIFO, a folder).
    """
    import rasterio

    path = Path(path)
    if path.exists() and not path.is_file():
        raise FootprintError(f"{path}: exists and is not a regular file; not replacing it")
    path = path.resolve()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tif", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a DSM is shared like any other file
    profile = {"driver": "GTiff", "width": z_m.shape[1], "height": z_m.shape[0], "count": 1, "dtype": "float32",
               "crs": crs, "transform": transform, "nodata": np.nan, "compress": "deflate", "predictor": 3,
               "tiled": z_m.shape[0] >= 256 and z_m.shape[1] >= 256}
    try:
        with rasterio.open(tmp, "w", **profile) as dst:
            dst.write(z_m.astype(np.float32), 1)
            dst.set_band_description(1, "surface height (ground + extruded footprints), m")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def main(argv=None) -> int:
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="geoloc-dsm-footprints", description=__doc__.split("\n\n")[0])
    ap.add_argument("footprints", help="GeoPackage / GeoJSON / Shapefile / .osm.pbf with building polygons")
    ap.add_argument("-o", "--output", required=True, help="DSM GeoTIFF to write")
    ap.add_argument("--crs", help="grid CRS (default: the file's, if projected)")
    ap.add_argument("--cell-m", type=float, default=1.0)
    ap.add_argument("--bounds", help="XMIN,YMIN,XMAX,YMAX in the grid CRS (default: the footprints' extent + pad)")
    ap.add_argument("--pad-m", type=float, default=0.0)
    ap.add_argument("--ground-m", type=float, default=0.0, help="flat ground height when no --dtm")
    ap.add_argument("--dtm", help="ground raster resampled onto the grid")
    ap.add_argument("--level-height-m", type=float, default=3.0)
    ap.add_argument("--default-height-m", type=float, default=6.0)
    ap.add_argument("--layer")
    args = ap.parse_args(argv)
    stats = FootprintStats()
    try:
        bounds = [float(v) for v in args.bounds.split(",")] if args.bounds else None
        if bounds is not None and len(bounds) != 4:
            raise FootprintError("--bounds needs XMIN,YMIN,XMAX,YMAX")
        z, transform, crs = build_dsm(args.footprints, crs=args.crs, cell_m=args.cell_m, bounds=bounds,
                                      ground_m=args.ground_m, dtm=args.dtm, level_height_m=args.level_height_m,
                                      default_height_m=args.default_height_m, pad_m=args.pad_m, layer=args.layer,
                                      stats=stats)
        write_geotiff(args.output, z, transform, crs)
    except (FootprintError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {args.output}: {z.shape[1]} x {z.shape[0]} cells of {args.cell_m:g} m in {crs.to_string()}; "
          f"{stats.summary()}")
    return 0
