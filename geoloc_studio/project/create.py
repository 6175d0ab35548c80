"""Create a new project folder from its inputs, with defaults derived from them."""

from __future__ import annotations

import os
from datetime import UTC, datetime, timedelta
from pathlib import Path

import tomlkit

from geoloc_studio.errors import InputError
from geoloc_studio.fsutil import atomic_write_text
from geoloc_studio.project.model import SCHEMA_VERSION, ForecastSettings
from geoloc_studio.project.project import PROJECT_FILE, Project, stored_path, validate
from geoloc_studio.project.schema import ValidationError


def default_crs(dsm_paths: list[Path], route_path: Path, route_layer: str | None) -> str:
    """The DSM's projected CRS, else the UTM zone of the route."""
    from pyproj import CRS

    from geoloc_studio.terrain.dsm import open_raster

    with open_raster(dsm_paths[0]) as ds:
        if ds.crs is not None and CRS.from_user_input(ds.crs).is_projected:
            epsg = ds.crs.to_epsg()
            return f"EPSG:{epsg}" if epsg else ds.crs.to_wkt()
    from geoloc_studio.route import read_route

    return read_route(route_path, route_layer).crs.to_string()


def _readable(dsm_paths: list[Path], dtm_path: Path | None, route_path: Path, route_layer: str | None,
              crs: str) -> None:
    """Open what the first forecast opens first: a route or a tile that cannot be read is refused
    now, before any project file exists, not by the new project's first `check`."""
    from geoloc_studio.route import read_route
    from geoloc_studio.terrain.dsm import open_raster

    for path, kind in [*((p, "DSM") for p in dsm_paths), *([(dtm_path, "DTM")] if dtm_path else [])]:
        with open_raster(path, kind=kind):
            pass
    read_route(route_path, route_layer, crs)


def default_window(element_paths: list[Path]) -> tuple[datetime, datetime]:
    """24 hours from the whole hour before the element sets' median epoch."""
    start = _median_epoch(_satellites(element_paths)).replace(minute=0, second=0, microsecond=0)
    return start, start + timedelta(days=1)


def _satellites(element_paths: list[Path]):
    from geoloc_studio.satellites.elements import load_elements

    satellites, problems = load_elements(element_paths, strict=False)
    if not satellites:
        first = f" ({problems[0]})" if problems else ""
        raise InputError(f"{element_paths[0]}: no usable element sets found{first}", element_paths[0])
    return satellites


def _median_epoch(satellites) -> datetime:
    epochs = sorted(s.epoch_utc for s in satellites)
    return epochs[len(epochs) // 2]


def _array(items: list[str]):
    """A TOML array, one item per line once it would not fit on one."""
    arr = tomlkit.array()
    arr.extend(items)
    return arr.multiline(len(items) > 1)


_MAPPING_COMMENTS = {
    "geoid_height_m": "geoid above the WGS84 ellipsoid (m), taken off the drives' GNSS altitudes so map heights "
                      "match the DSM; `geoloc-studio check` measures it per drive against the DTM (0 when a "
                      "receiver reports orthometric heights)",
    "antenna_above_camera_m": "lever arm: GNSS antenna phase centre above the camera centre (m)",
    "gnss_time_offset_s": "the receiver stamps its fixes this late (s); `build-map` estimates it where speed or "
                          "heading vary (georef.gnss_time_offset in the pack manifest)",
    "use_odometry": "use a drive's wheel odometry (nav_msgs/Odometry or TwistStamped topic) as the distance "
                    "travelled between keyframes; its scale error is estimated (build-map --no-odometry: off)",
}


def _mapping_table():
    """The ``[mapping]`` section with every setting at its default, each with its comment."""
    from geoloc_studio.project.model import MappingSettings

    table = tomlkit.table()
    table.add(tomlkit.comment("visual map builds (geoloc-studio build-map / relocalise)"))
    for key, value in MappingSettings().model_dump(mode="python").items():
        item = tomlkit.item(value)  # an item, not the value: tomlkit hands a bool back as a plain bool
        if key in _MAPPING_COMMENTS:
            item.comment(_MAPPING_COMMENTS[key])
        table.add(key, item)
    return table


def create_project(
    folder: str | os.PathLike,
    route: str | os.PathLike,
    dsm: list[str | os.PathLike],
    elements: list[str | os.PathLike],
    *,
    route_layer: str | None = None,
    dtm: str | os.PathLike | None = None,
    name: str | None = None,
    crs: str | None = None,
    start_utc: datetime | None = None,
    end_utc: datetime | None = None,
    antenna_height_m: float | None = None,
) -> Project:
    """Write ``folder/project.toml`` for these inputs and return the loaded project.

    Refuses to overwrite an existing project file.
    """
    root = Path(folder).resolve()
    file = root / PROJECT_FILE
    if file.exists():
        raise InputError(f"{file}: a project already exists here; open it or choose another folder", file)
    inputs = [Path(route), *map(Path, dsm), *map(Path, elements), *([Path(dtm)] if dtm else [])]
    for path in inputs:
        if not path.exists():
            raise InputError(f"{path}: file not found", path)
    dsm_paths = [Path(p) for p in dsm]
    crs = crs or default_crs(dsm_paths, Path(route), route_layer)
    _readable(dsm_paths, Path(dtm) if dtm else None, Path(route), route_layer, crs)
    satellites = _satellites([Path(p) for p in elements])
    if start_utc is None or end_utc is None:
        start_default = _median_epoch(satellites).replace(minute=0, second=0, microsecond=0)
        start_utc = start_utc or start_default
        end_utc = end_utc or (start_utc + timedelta(days=1))
    if end_utc <= start_utc:
        raise InputError(f"--end {end_utc.isoformat()} must be after --start {start_utc.isoformat()}")
    # only the constellations the element sets hold: a forecast of the others could not run
    present = [c for c in ("gps", "galileo", "glonass", "beidou") if any(s.constellation == c for s in satellites)]
    if not present:
        present = sorted({s.constellation for s in satellites})

    def rel(p) -> str:
        return stored_path(p, root)

    doc = tomlkit.document()
    doc.add(tomlkit.comment("geoloc-studio project: inputs, forecast settings, segments and map builds."))
    doc.add(tomlkit.comment("Paths are relative to this folder. Derived data lives in cache/ and can be deleted."))
    doc["schema_version"] = SCHEMA_VERSION
    doc["name"] = name or root.name
    doc["description"] = ""
    doc["crs"] = crs
    inputs_t = tomlkit.table()
    inputs_t["dsm"] = _array([rel(p) for p in dsm])
    if dtm:
        inputs_t["dtm"] = rel(dtm)
    inputs_t["elements"] = _array([rel(p) for p in elements])
    route_t = tomlkit.table()
    route_t["path"] = rel(route)
    if route_layer:
        route_t["layer"] = route_layer
    inputs_t["route"] = route_t
    doc["inputs"] = inputs_t
    try:
        forecast = ForecastSettings(start_utc=start_utc.astimezone(UTC), end_utc=end_utc.astimezone(UTC),
                                    constellations=present,
                                    **({} if antenna_height_m is None else {"antenna_height_m": antenna_height_m}))
    except ValidationError as exc:
        raise InputError(f"{file}: {exc.errors()[0]['msg'].removeprefix('Value error, ')}", file) from None
    doc["forecast"] = forecast.model_dump(mode="python")
    doc["mapping"] = _mapping_table()
    model = validate(doc.unwrap(), file)
    root.mkdir(parents=True, exist_ok=True)
    atomic_write_text(file, tomlkit.dumps(doc))
    return Project(root, model, tomlkit.parse(tomlkit.dumps(doc)))
