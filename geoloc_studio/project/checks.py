"""Input checks for a project, done for real: every file is opened and measured.

Each finding says what was found and, when it is a problem, how to fix it. ``error`` findings
mean a forecast cannot run; ``warning`` findings mean it runs but part of the answer is weaker.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from geoloc_studio.errors import GeolocError

#: A multi-part route's parts are joined end to end; a straight join longer than this is worth a
#: look (parts in the wrong order, or two routes in one file), shorter ones are digitising gaps.
ROUTE_JOIN_GAP_M = 5.0

Level = Literal["ok", "warning", "error"]


@dataclass(frozen=True)
class Finding:
    level: Level
    topic: str  # route | dsm | dtm | coverage | elements | drives | mapping
    message: str
    fix: str = ""


def check_project(project) -> list[Finding]:
    """All input checks of ``project``, in the order a user would fix them."""
    findings: list[Finding] = []
    model = project.model
    route_xy = _check_route(project, findings)
    dsm_footprints = _check_rasters(project, model.inputs.dsm, "dsm", findings)
    if model.inputs.dtm:
        _check_rasters(project, [model.inputs.dtm], "dtm", findings)
    if route_xy is not None and dsm_footprints:
        _check_coverage(route_xy, dsm_footprints, model.forecast.max_distance_m, findings)
    _check_elements(project, findings)
    _check_drives(project, findings)
    if route_xy is not None:
        _check_segments(project, route_xy, findings)
    _check_outside(project, findings)
    _check_mapping(project, findings)
    return findings


def _check_segments(project, route_xy, findings: list[Finding]) -> None:
    import numpy as np

    length_m = float(np.hypot(*np.diff(route_xy, axis=0).T).sum())
    for i, s in enumerate(project.model.segments):
        if s.end_m > length_m + 0.5:
            findings.append(Finding("error", "segments",
                                    f"segments[{i}] {s.id}: end_m = {s.end_m:g} lies beyond the route's end "
                                    f"({length_m:.1f} m)",
                                    f"set end_m <= {length_m:.1f} or re-run the forecast"))


def _check_outside(project, findings: list[Finding]) -> None:
    inp = project.model.inputs
    stored = [("route", inp.route.path), *(("dsm", p) for p in inp.dsm), *(("dtm", p) for p in [inp.dtm] if p),
              *(("elements", p) for p in inp.elements), *(("drives", d.path) for d in inp.drives)]
    for topic, rel in stored:
        try:
            outside = project.outside(rel)
        except GeolocError as exc:
            findings.append(Finding("error", topic, str(exc), "fix the path"))
            continue
        if not outside:
            continue
        if Path(rel).is_absolute():
            findings.append(Finding("ok", topic, f"{rel}: outside the project folder (stored absolute: moving "
                                                 "the project keeps it, copying the project elsewhere does not)"))
        else:
            findings.append(Finding("warning", topic, f"{rel}: outside the project folder, stored relative: "
                                                      "moving the project folder breaks it",
                                    f"store it as the absolute path {project.resolve(rel)}, or copy it into the project"))


def _check_route(project, findings: list[Finding]):
    from geoloc_studio.route import read_route

    route = project.model.inputs.route
    try:
        line = read_route(project.resolve(route.path), route.layer, project.model.crs)
    except GeolocError as exc:
        findings.append(Finding("error", "route", str(exc), "fix the file or point inputs.route.path at a line file"))
        return None
    findings.append(
        Finding("ok", "route", f"{route.path}: {line.length_m:.0f} m, {len(line.xy_m)} vertices, in {project.model.crs}")
    )
    gaps = [(at_m, gap_m) for at_m, gap_m in line.joins_m if gap_m > ROUTE_JOIN_GAP_M]
    if gaps:
        at_m, gap_m = max(gaps, key=lambda g: g[1])
        findings.append(Finding("warning", "route", f"{route.path}: {len(line.joins_m) + 1} parts joined end to end; "
                                f"{len(gaps)} join(s) bridge more than {ROUTE_JOIN_GAP_M:g} m with a straight line, "
                                f"the widest {gap_m:.0f} m at chainage {at_m:.0f} m",
                                "check that the parts are one route in driving order, or join them in the file"))
    spacing = project.model.forecast.sample_spacing_m
    from geoloc_studio.budget import available_bytes

    if line.length_m / spacing * 8 * 24 > 0.6 * available_bytes():
        findings.append(Finding("error", "route", f"{route.path}: {line.length_m:,.0f} m every {spacing:g} m is "
                                f"{line.length_m / spacing:,.0f} samples: more than this machine's memory holds",
                                "use a larger forecast.sample_spacing_m"))
    return line.xy_m


def _check_rasters(project, rel_paths: list[str], topic: str, findings: list[Finding]):
    from pyproj import CRS, Transformer
    from shapely.geometry import box
    from shapely.ops import transform as shp_transform

    from geoloc_studio.terrain.dsm import open_raster, raster_grid_problem

    kind = topic.upper()
    work = CRS.from_user_input(project.model.crs)
    footprints = []
    for rel in rel_paths:
        path = project.resolve(rel)
        try:
            ds = open_raster(path, kind)
        except GeolocError as exc:
            findings.append(Finding("error", topic, f"{rel}: {_after_path(exc, path)}",
                                    f"fix inputs.{topic}, or re-export it as GeoTIFF"))
            continue
        with ds:
            problem = raster_grid_problem(ds, path, kind)
            if problem:
                findings.append(Finding("error", topic, f"{rel}: {problem.split(': ', 1)[1]}",
                                        "re-export it north-up in a projected CRS (gdalwarp -t_srs EPSG:...)"))
                continue
            crs, bounds, res, shape, nodata = ds.crs, ds.bounds, ds.res, ds.shape, ds.nodata
            try:
                stats = raster_stats(ds)
            except Exception as exc:  # noqa: BLE001 - GDAL raises many kinds on damaged blocks
                findings.append(Finding("error", topic, f"{rel}: cannot be read ({str(exc)[:200]})", "re-export it"))
                continue
        src = CRS.from_wkt(crs.to_wkt())
        bad = _height_findings(rel, kind, stats)
        findings += [Finding(level, topic, msg, fix) for level, msg, fix in bad]
        if any(level == "error" for level, _, _ in bad):
            continue
        fp = box(*bounds)
        if src != work:
            tr = Transformer.from_crs(src, work, always_xy=True)
            fp = shp_transform(tr.transform, fp.segmentize(max(res) * 50))
        footprints.append(fp)
        findings.append(
            Finding("ok", topic, f"{rel}: {shape[1]} x {shape[0]} cells of {res[0]:g} m, {src.to_string()}, "
                    f"heights {stats['min_m']:.1f}..{stats['max_m']:.1f} m"
                    f"{'' if nodata is not None else ', no nodata value'}")
        )
    return footprints


def _after_path(exc: Exception, path: Path) -> str:
    text = str(exc)
    return text.split(": ", 1)[1] if text.startswith(str(path)) and ": " in text else text


def raster_stats(ds, max_rows_per_read: int = 512) -> dict:
    """Counts of a raster's cells read block by block (memory stays small for any size):
    nodata (incl. NaN), infinite, outside the plausible range, and the range of the rest."""
    import numpy as np

    from geoloc_studio.terrain.dsm import MAX_HEIGHT_M, MIN_HEIGHT_M

    total = nodata = inf = implausible = 0
    lo, hi = np.inf, -np.inf
    rows = max(1, min(max_rows_per_read, int(4_000_000 // max(1, ds.width))))
    from rasterio.windows import Window

    for r0 in range(0, ds.height, rows):
        block = ds.read(1, window=Window(0, r0, ds.width, min(rows, ds.height - r0)), masked=True)
        data = np.ma.getdata(block).astype(np.float64)
        mask = np.ma.getmaskarray(block) | np.isnan(data)
        total += data.size
        nodata += int(mask.sum())
        valid = data[~mask]
        is_inf = np.isinf(valid)
        inf += int(is_inf.sum())
        finite = valid[~is_inf]
        out = (finite < MIN_HEIGHT_M) | (finite > MAX_HEIGHT_M)
        implausible += int(out.sum())
        good = finite[~out]
        if good.size:
            lo, hi = min(lo, float(good.min())), max(hi, float(good.max()))
    return {"cells": total, "nodata": nodata, "inf": inf, "implausible": implausible, "min_m": lo, "max_m": hi}


def _height_findings(rel: str, kind: str, st: dict) -> list[tuple[str, str, str]]:
    from geoloc_studio.terrain.dsm import MAX_HEIGHT_M, MIN_HEIGHT_M

    out = []
    share = st["nodata"] / st["cells"] if st["cells"] else 1.0
    if share >= 1.0:
        out.append(("error", f"{rel}: every cell is nodata (or NaN): the {kind} holds no heights",
                    "re-export the tile; check its nodata value"))
    elif share > 0.5:
        out.append(("warning", f"{rel}: {share:.0%} of the cells are nodata",
                    "the forecast treats them as unknown; fill the gaps or add tiles"))
    if st["inf"]:
        out.append(("error", f"{rel}: {st['inf']} cell(s) hold infinite heights: a damaged tile", "re-export it"))
    if st["implausible"]:
        out.append(("error", f"{rel}: {st['implausible']} cell(s) hold heights outside {MIN_HEIGHT_M:g}..{MAX_HEIGHT_M:g} m: "
                             "a damaged tile, heights not in metres, or an unset nodata value",
                    "re-export it; set its nodata value (gdal_edit.py -a_nodata)"))
    return out


def _check_coverage(route_xy, footprints, max_distance_m: float, findings: list[Finding]) -> None:
    from shapely import LineString, union_all

    covered = union_all(footprints)
    line = LineString(route_xy)
    outside_m = line.difference(covered).length
    if outside_m > 0.01 * line.length:
        findings.append(Finding("error", "coverage", f"{outside_m:.0f} m of the route lie outside the DSM",
                                "add DSM tiles covering the whole route"))
        return
    zone = line.buffer(max_distance_m)
    gap = zone.difference(covered)
    missing = gap.area / zone.area
    if missing > 0.001:
        x0, y0, x1, y1 = gap.bounds
        findings.append(Finding(
            "warning", "coverage",
            f"the DSM covers {100 * (1 - missing):.1f}% of the route buffered by max_distance_m = {max_distance_m:g} m; "
            f"missing: {gap.area / 1e6:.3f} km2 within ({x0:.0f}, {y0:.0f})-({x1:.0f}, {y1:.0f}); samples whose rays "
            "leave the DSM early are reported as unknown, not as open sky nor as denied",
            f"request DSM tiles for the bbox {x0:.0f},{y0:.0f},{x1:.0f},{y1:.0f} (working CRS), "
            "or lower forecast.max_distance_m",
        ))
    else:
        findings.append(Finding("ok", "coverage", f"the DSM covers the route plus {max_distance_m:g} m"))


def _check_elements(project, findings: list[Finding]) -> None:
    from geoloc_studio.satellites.elements import epoch_problems, load_elements, stale_warnings

    settings = project.model.forecast
    paths = []
    for rel in project.model.inputs.elements:
        path = project.resolve(rel)
        if path.exists():
            paths.append(path)
        else:
            findings.append(Finding("error", "elements", f"{rel}: file not found ({path})", "fix inputs.elements"))
    readable = []
    for path in paths:
        try:
            load_elements([path], strict=False)
        except GeolocError as exc:
            findings.append(Finding("error", "elements", str(exc), "re-download the element set or fix inputs.elements"))
        else:
            readable.append(path)
    if not readable:
        return
    satellites, problems = load_elements(readable, strict=False)
    for problem in problems:
        findings.append(Finding("error", "elements", problem, "re-download the element set or delete the bad record"))
    wanted = [s for s in satellites if s.constellation in settings.constellations]
    counts = {c: sum(s.constellation == c for s in wanted) for c in settings.constellations}
    missing = [c for c, n in counts.items() if n == 0]
    if missing:
        findings.append(Finding("error", "elements", f"no element sets for {', '.join(missing)}",
                                "add their TLE/OMM files or drop them from forecast.constellations"))
    if wanted:
        summary = ", ".join(f"{c} {n}" for c, n in counts.items() if n)
        findings.append(Finding("ok", "elements", f"{len(wanted)} satellites ({summary})"))
    for problem in epoch_problems(wanted, settings.start_utc, settings.end_utc):
        findings.append(Finding("error", "elements", problem,
                                "download element sets for the time window, or move forecast.start_utc/end_utc"))
    for warning in stale_warnings(wanted, settings.start_utc, settings.end_utc):
        findings.append(Finding("warning", "elements", warning,
                                "use element sets from within a few days of the time window"))


def _check_drives(project, findings: list[Finding]) -> None:
    for drive in project.model.inputs.drives:
        path: Path = project.resolve(drive.path)
        if not path.exists():
            findings.append(Finding("error", "drives", f"{drive.name}: {drive.path} not found ({path})",
                                    "fix inputs.drives.path or remove the drive"))
        else:
            findings.append(Finding("ok", "drives", f"{drive.name}: {drive.path} ({path.stat().st_size / 1e6:.1f} MB)"))


def _check_mapping(project, findings: list[Finding]) -> None:
    """What the visual maps will rest on: a DTM (ground and wall terms) and the drives' heights."""
    model = project.model
    if not model.inputs.drives and not any(s.mode == "visual" for s in model.segments):
        return
    if not model.inputs.dtm:
        findings.append(Finding(
            "warning", "mapping", "no DTM: map builds get no ground or DSM-wall terms, so visual maps of long "
            "canyons drift along the street (docs/mapping.md)", "add a bare-ground DTM as inputs.dtm"))
        return
