"""Input checks for a project, done for real: every file is opened and measured.

Each finding says what was found and, when it is a problem, how to fix it. ``error`` findings
mean a forecast cannot run; ``warning`` findings mean it runs but part of the answer is weaker.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from geoloc_studio.errors import GeolocError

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
    _check_mapping(project, findings)
    return findings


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
    return line.xy_m


def _check_rasters(project, rel_paths: list[str], topic: str, findings: list[Finding]):
    import rasterio
    from pyproj import CRS, Transformer
    from rasterio.errors import RasterioIOError
    from shapely.geometry import box
    from shapely.ops import transform as shp_transform

    work = CRS.from_user_input(project.model.crs)
    footprints = []
    for rel in rel_paths:
        path = project.resolve(rel)
        if not path.exists():
            findings.append(Finding("error", topic, f"{rel}: file not found ({path})", f"fix inputs.{topic} or copy the file there"))
            continue
        try:
            with rasterio.open(path) as ds:
                crs, bounds, res, shape, nodata = ds.crs, ds.bounds, ds.res, ds.shape, ds.nodata
                ds.read(1, window=((0, min(1, ds.height)), (0, min(1, ds.width))))
        except RasterioIOError as exc:
            findings.append(Finding("error", topic, f"{rel}: cannot be read as a raster: {exc}", "re-export it as GeoTIFF"))
            continue
        if crs is None:
            findings.append(Finding("error", topic, f"{rel}: has no CRS", "assign one, e.g. gdal_edit.py -a_srs EPSG:27700"))
            continue
        src = CRS.from_user_input(crs)
        if not src.is_projected:
            findings.append(Finding("error", topic, f"{rel}: CRS {src.to_string()} is geographic; heights need metric cells",
                                    "reproject with gdalwarp -t_srs to a projected CRS"))
            continue
        fp = box(*bounds)
        if src != work:
            tr = Transformer.from_crs(src, work, always_xy=True)
            fp = shp_transform(tr.transform, fp.segmentize(max(res) * 50))
        footprints.append(fp)
        findings.append(
            Finding("ok", topic, f"{rel}: {shape[1]} x {shape[0]} cells of {res[0]:g} m, {src.to_string()}"
                    f"{'' if nodata is not None else ', no nodata value'}")
        )
    return footprints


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
    missing = zone.difference(covered).area / zone.area
    if missing > 0.001:
        findings.append(Finding(
            "warning", "coverage",
            f"the DSM covers {100 * (1 - missing):.1f}% of the route buffered by max_distance_m = {max_distance_m:g} m; "
            "samples whose rays leave the DSM early are reported as unknown, not as open sky",
            "add DSM tiles around the route, or lower forecast.max_distance_m",
        ))
    else:
        findings.append(Finding("ok", "coverage", f"the DSM covers the route plus {max_distance_m:g} m"))


def _check_elements(project, findings: list[Finding]) -> None:
    from geoloc_studio.satellites.elements import load_elements, stale_warnings

    settings = project.model.forecast
    paths = []
    for rel in project.model.inputs.elements:
        path = project.resolve(rel)
        if path.exists():
            paths.append(path)
        else:
            findings.append(Finding("error", "elements", f"{rel}: file not found ({path})", "fix inputs.elements"))
    if not paths:
        return
    satellites, problems = load_elements(paths, strict=False)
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
