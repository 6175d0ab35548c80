"""The project: a folder with a human-readable ``project.toml`` and a regenerable ``cache/``."""

from geoloc_studio.project.model import (
    SCHEMA_VERSION,
    DriveInput,
    ForecastSettings,
    Inputs,
    MapBuild,
    MappingSettings,
    ProjectModel,
    RouteInput,
    Segment,
)
from geoloc_studio.project.project import PROJECT_FILE, Project, ProjectError

__all__ = [
    "PROJECT_FILE",
    "SCHEMA_VERSION",
    "DriveInput",
    "ForecastSettings",
    "Inputs",
    "MapBuild",
    "MappingSettings",
    "Project",
    "ProjectError",
    "ProjectModel",
    "RouteInput",
    "Segment",
]
