"""The project file's schema (version 1) as typed records (``schema.py``: pydantic's API and wording).

Every rule a value must satisfy lives here, worded so that the message can follow
``project.toml: forecast.azimuth_step_deg = -2:`` and read as a sentence.
"""

from __future__ import annotations

import itertools
import math
import re
from datetime import UTC, datetime, timedelta
from typing import Literal, get_args

from geoloc_studio.project.schema import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

SCHEMA_VERSION = 1

CONSTELLATIONS = ("gps", "galileo", "glonass", "beidou", "qzss", "other")
#: How many receiver clock unknowns the position solution carries (see docs/forecast.md).
CLOCK_MODELS = ("per_constellation", "single")
DRIVE_TOPIC_ROLES = ("image", "camera_info", "gnss", "imu", "odometry")


#: Segment ids, drive names and job names become file and folder names (maps/<id>,
#: cache/mapping/<segment>--<drive>): letters, digits, '-' and '_' only, starting with a letter
#: or digit, so no name can be '..', absolute, hidden or carry a separator.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")
NAME_RULE = "must be 1-64 letters, digits, '-' or '_', starting with a letter or digit (it becomes a folder name)"


def check_name(value: str) -> str:
    if not isinstance(value, str) or not NAME_PATTERN.fullmatch(value) or "--" in value:
        raise ValueError(NAME_RULE + ("; '--' is reserved as the segment--drive separator" if "--" in str(value) else ""))
    return value


def _no_control(value: str) -> str:
    bad = sorted({f"U+{ord(c):04X}" for c in value if (ord(c) < 32 and c not in "\t") or 127 <= ord(c) < 160})
    if bad:
        raise ValueError(f"must not contain control characters (found {', '.join(bad)})")
    return value


#: Validation context key: leave PROJ's check of ``crs`` to a later :func:`check_crs` (the app
#: draws the project meanwhile: see ``Project.load``). Every other rule is checked as always.
CRS_LATER = "crs_checked_later"


def check_crs(v: str) -> str:
    """``v`` if PROJ knows it as a projected CRS with metre axes, else ValueError saying why."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        crs = CRS.from_user_input(v)
    except CRSError:
        raise ValueError("is not a CRS that PROJ knows (use e.g. 'EPSG:27700')") from None
    if not crs.is_projected:
        raise ValueError("must be a projected CRS in metres (a UTM zone or a national grid), not geographic")
    unit = crs.axis_info[0].unit_name if crs.axis_info else "metre"
    if unit not in ("metre", "meter"):
        raise ValueError(f"must have metre axes, not {unit!r}")
    return v


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class RouteInput(_Strict):
    path: str = Field(min_length=1)
    layer: str | None = None

    @field_validator("path", "layer")
    @classmethod
    def _printable(cls, v: str | None) -> str | None:
        return v if v is None else _no_control(v)


class DriveInput(_Strict):
    name: str = Field(min_length=1)
    path: str = Field(min_length=1)
    topics: dict[str, str] = Field(default_factory=dict)

    @field_validator("name")
    @classmethod
    def _name_is_a_word(cls, v: str) -> str:
        return check_name(v)

    @field_validator("path")
    @classmethod
    def _printable(cls, v: str) -> str:
        return _no_control(v)

    @field_validator("topics")
    @classmethod
    def _known_roles(cls, v: dict[str, str]) -> dict[str, str]:
        unknown = sorted(set(v) - set(DRIVE_TOPIC_ROLES))
        if unknown:
            raise ValueError(f"unknown topic role(s) {unknown}: the roles are {list(DRIVE_TOPIC_ROLES)}")
        return v


class Inputs(_Strict):
    route: RouteInput
    dsm: list[str] = Field(min_length=1)
    dtm: str | None = None
    elements: list[str] = Field(min_length=1)
    drives: list[DriveInput] = Field(default_factory=list)

    @field_validator("dsm", "elements")
    @classmethod
    def _printable_paths(cls, v: list[str]) -> list[str]:
        for p in v:
            if not p:
                raise ValueError("must not hold an empty path")
            _no_control(p)
        return v

    @field_validator("dtm")
    @classmethod
    def _printable_dtm(cls, v: str | None) -> str | None:
        return v if v is None else _no_control(v)

    @field_validator("drives")
    @classmethod
    def _unique_drive_names(cls, v: list[DriveInput]) -> list[DriveInput]:
        names = [d.name for d in v]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"drive names must be unique; repeated: {dup}")
        return v


MAX_STEP_S = 31 * 86400


def _default_start() -> datetime:
    return datetime(2022, 2, 4, 6, 0, tzinfo=UTC)


class ForecastSettings(_Strict):
    sample_spacing_m: float = 5.0
    antenna_height_m: float = 1.5
    azimuth_step_deg: float = 2.0
    max_distance_m: float = 500.0
    elevation_cutoff_deg: float = 10.0
    start_utc: datetime = Field(default_factory=_default_start)
    end_utc: datetime = Field(default_factory=lambda: _default_start() + timedelta(days=1))
    step_s: int = 300
    constellations: list[str] = Field(default_factory=lambda: ["gps", "galileo", "glonass", "beidou"])
    min_satellites: int = 4
    max_pdop: float = 6.0
    # per_constellation: one clock unknown per constellation used; single: one clock, the
    # inter-system biases known (broadcast or estimated by the receiver).
    clock_model: Literal["per_constellation", "single"] = "per_constellation"
    availability_threshold: float = 0.95
    min_segment_length_m: float = 20.0
    merge_gap_m: float = 30.0
    margin_m: float = 20.0

    @field_validator("sample_spacing_m")
    @classmethod
    def _spacing(cls, v: float) -> float:
        if not (0 < v <= 100):
            raise ValueError("must be > 0 and <= 100 (metres between route samples)")
        return v

    @field_validator("antenna_height_m")
    @classmethod
    def _antenna(cls, v: float) -> float:
        if not (0 <= v <= 20):
            raise ValueError("must be between 0 and 20 (metres above ground)")
        return v

    @field_validator("azimuth_step_deg")
    @classmethod
    def _azimuth_step(cls, v: float) -> float:
        n = 360.0 / v if v > 0 else 0.0
        if not (0.01 <= v <= 90 and abs(n - round(n)) < 1e-9):
            raise ValueError("must be > 0 and divide 360 (from 0.01 to 90 degrees)")
        return v

    @field_validator("max_distance_m")
    @classmethod
    def _max_distance(cls, v: float) -> float:
        if not (0 < v <= 20000):
            raise ValueError("must be > 0 and <= 20000")
        return v

    @field_validator("elevation_cutoff_deg")
    @classmethod
    def _cutoff(cls, v: float) -> float:
        if not (0 <= v < 90):
            raise ValueError("must be >= 0 and < 90")
        return v

    @field_validator("start_utc", "end_utc")
    @classmethod
    def _aware(cls, v: datetime) -> datetime:
        if v.tzinfo is None:
            raise ValueError("must include a UTC offset, e.g. 2022-02-04T06:00:00Z")
        return v.astimezone(UTC)

    @field_validator("step_s")
    @classmethod
    def _step(cls, v: int) -> int:
        if not 0 < v <= MAX_STEP_S:
            raise ValueError(f"must be > 0 and <= {MAX_STEP_S} (seconds between epochs; {MAX_STEP_S} s is 31 days)")
        return v

    @field_validator("constellations")
    @classmethod
    def _constellations(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError(f"must name at least one of {list(CONSTELLATIONS)}")
        bad = [c for c in v if c not in CONSTELLATIONS]
        if bad:
            raise ValueError(f"unknown constellation(s) {bad}: choose from {list(CONSTELLATIONS)}")
        if len(set(v)) != len(v):
            raise ValueError("must not repeat a constellation")
        return v

    @field_validator("min_satellites")
    @classmethod
    def _min_sats(cls, v: int) -> int:
        if not (4 <= v <= 64):
            raise ValueError("must be >= 4 (three position unknowns and the receiver clock) and <= 64")
        return v

    @field_validator("max_pdop")
    @classmethod
    def _pdop(cls, v: float) -> float:
        if not (v >= 1):
            raise ValueError("must be >= 1 (PDOP is never below 1)")
        return v

    @field_validator("availability_threshold")
    @classmethod
    def _threshold(cls, v: float) -> float:
        if not (0 < v <= 1):
            raise ValueError("must be > 0 and <= 1 (share of epochs with a fix)")
        return v

    @field_validator("min_segment_length_m", "merge_gap_m", "margin_m")
    @classmethod
    def _non_negative(cls, v: float) -> float:
        if not (v >= 0 and math.isfinite(v)):
            raise ValueError("must be >= 0")
        return v

    @model_validator(mode="after")
    def _window(self) -> ForecastSettings:
        if self.end_utc <= self.start_utc:
            raise ValueError(f"end_utc ({self.end_utc:%Y-%m-%dT%H:%M:%SZ}) must be after start_utc")
        n_epochs = (self.end_utc - self.start_utc).total_seconds() / self.step_s
        if n_epochs > 100_000:
            raise ValueError(f"the time window holds {n_epochs:.0f} epochs; use a larger step_s (at most 100000 epochs)")
        return self


class Segment(_Strict):
    id: str = Field(min_length=1)
    start_m: float
    end_m: float
    mode: Literal["gnss", "visual"] = "visual"
    source: Literal["auto", "manual"] = "auto"
    note: str = ""

    @field_validator("id")
    @classmethod
    def _id_is_a_name(cls, v: str) -> str:
        return check_name(v)

    @field_validator("note")
    @classmethod
    def _printable(cls, v: str) -> str:
        return _no_control(v)

    @field_validator("start_m")
    @classmethod
    def _start(cls, v: float) -> float:
        if not (v >= 0 and math.isfinite(v)):
            raise ValueError("must be >= 0 (chainage in metres from the route start)")
        return v

    @field_validator("end_m")
    @classmethod
    def _end(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError("must be a finite chainage in metres")
        return v

    @model_validator(mode="after")
    def _order(self) -> Segment:
        if not self.end_m > self.start_m:
            raise ValueError(f"end_m ({self.end_m:g}) must be greater than start_m ({self.start_m:g})")
        return self

    @property
    def length_m(self) -> float:
        return self.end_m - self.start_m


#: The life of a long job (a map build): queued -> running -> one of the terminal statuses.
JobStatus = Literal["queued", "running", "done", "failed", "cancelled"]
JOB_STATUSES: tuple[JobStatus, ...] = get_args(JobStatus)
TERMINAL_STATUSES: frozenset[JobStatus] = frozenset({"done", "failed", "cancelled"})


class MapBuild(_Strict):
    segment_id: str = Field(min_length=1)
    drive: str = Field(min_length=1)
    status: JobStatus = "queued"
    map_pack: str | None = None
    stats: dict[str, float | int | str] = Field(default_factory=dict)

    @field_validator("segment_id", "drive")
    @classmethod
    def _names(cls, v: str) -> str:
        return check_name(v)

    @field_validator("map_pack")
    @classmethod
    def _pack_under_maps(cls, v: str | None) -> str | None:
        if v is not None and not (v.startswith("maps/") and NAME_PATTERN.fullmatch(v[len("maps/"):])):
            raise ValueError("must be maps/<segment id> (map packs live in the project's maps/ folder)")
        return v


class MappingSettings(_Strict):
    # GNSS altitudes are ellipsoidal, DSM heights orthometric; no geoid grid ships with PROJ
    # here, so the site's geoid height (N) is a setting. London: ~45.9 m (OSGM15 / EGM2008).
    geoid_height_m: float = 0.0
    # lever arm: how far the GNSS antenna's phase centre stands above the camera centre
    antenna_above_camera_m: float = 0.0
    # the GNSS receiver stamps its fixes this late (s): a fix stamped T is the position at T - offset
    gnss_time_offset_s: float = 0.0
    # the drives' wheel odometry (nav_msgs/Odometry, TwistStamped) measures the distance between keyframes
    use_odometry: bool = True

    @field_validator("gnss_time_offset_s")
    @classmethod
    def _offset(cls, v: float) -> float:
        if not (-2 <= v <= 2):
            raise ValueError("must be between -2 and 2 s (a receiver's latency, not a clock error)")
        return v

    @field_validator("antenna_above_camera_m")
    @classmethod
    def _lever(cls, v: float) -> float:
        if not (-5 <= v <= 5):
            raise ValueError("must be between -5 and 5 (the antenna is on the same vehicle as the camera)")
        return v

    @field_validator("geoid_height_m")
    @classmethod
    def _geoid(cls, v: float) -> float:
        if not (-110 <= v <= 90):
            raise ValueError("must be between -110 and 90 (the geoid's extremes above the WGS84 ellipsoid)")
        return v


class NetworkSettings(_Strict):
    """``[network]``: the road network that ``forecast-network --project`` and the app forecast."""

    path: str = Field(min_length=1)  # .osm.pbf / .osm, GeoPackage, Shapefile, GeoJSON; relative to the project
    layer: str | None = None
    highways: str = "drivable"  # OSM classes: 'drivable', 'all', or a comma list such as 'primary,residential'
    tile_m: float = 500.0  # task size: edges whose midpoints share a tile

    @field_validator("path", "layer", "highways")
    @classmethod
    def _printable(cls, v: str | None) -> str | None:
        return v if v is None else _no_control(v)

    @field_validator("tile_m")
    @classmethod
    def _tile(cls, v: float) -> float:
        if not (math.isfinite(v) and v > 0):
            raise ValueError("must be > 0")
        return v


class RegionSettings(_Strict):
    """``[region]``: the box that ``availability-map --project`` and the app map."""

    bbox: list[float] = Field(min_length=4, max_length=4)  # xmin, ymin, xmax, ymax in the project CRS
    spacing_m: float = 10.0
    tile_cells: int = 32
    open_ground_m: float = 1.0

    @field_validator("bbox")
    @classmethod
    def _box(cls, v: list[float]) -> list[float]:
        if not all(math.isfinite(c) for c in v) or not (v[0] < v[2] and v[1] < v[3]):
            raise ValueError("must be four finite numbers [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax")
        return v

    @field_validator("spacing_m", "open_ground_m")
    @classmethod
    def _positive(cls, v: float) -> float:
        if not (math.isfinite(v) and v > 0):
            raise ValueError("must be > 0")
        return v

    @field_validator("tile_cells")
    @classmethod
    def _cells(cls, v: int) -> int:
        if v < 1:
            raise ValueError("must be >= 1")
        return v


class ProjectModel(_Strict):
    schema_version: int = SCHEMA_VERSION
    name: str = Field(min_length=1)
    description: str = ""
    crs: str
    inputs: Inputs
    forecast: ForecastSettings = Field(default_factory=ForecastSettings)
    mapping: MappingSettings = Field(default_factory=MappingSettings)
    segments: list[Segment] = Field(default_factory=list)
    map_builds: list[MapBuild] = Field(default_factory=list)
    network: NetworkSettings | None = None
    region: RegionSettings | None = None

    @field_validator("name", "description")
    @classmethod
    def _printable(cls, v: str) -> str:
        return _no_control(v)

    @field_validator("crs")
    @classmethod
    def _projected(cls, v: str, info: ValidationInfo) -> str:
        if info.context and info.context.get(CRS_LATER):
            return v
        return check_crs(v)

    @field_validator("segments")
    @classmethod
    def _segments_disjoint(cls, v: list[Segment]) -> list[Segment]:
        ids = [s.id for s in v]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"segment ids must be unique; repeated: {dup}")
        ordered = sorted(v, key=lambda s: s.start_m)
        for a, b in itertools.pairwise(ordered):
            if b.start_m < a.end_m:
                raise ValueError(
                    f"segments {a.id} ({a.start_m:g}-{a.end_m:g} m) and {b.id} "
                    f"({b.start_m:g}-{b.end_m:g} m) overlap"
                )
        return v

    def segment(self, segment_id: str) -> Segment:
        for s in self.segments:
            if s.id == segment_id:
                return s
        known = ", ".join(s.id for s in self.segments) or "none"
        raise KeyError(f"no segment {segment_id!r} (segments: {known})")

    def drive(self, name: str) -> DriveInput:
        for d in self.inputs.drives:
            if d.name == name:
                return d
        known = ", ".join(d.name for d in self.inputs.drives) or "none"
        raise KeyError(f"no drive {name!r} (drives: {known})")
