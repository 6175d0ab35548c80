"""The project: a folder with a human-readable ``project.toml`` and a regenerable ``cache/``.

Entry points: `Project.load` / `Project.save`, the typed records of the file (``model.py`` on ``schema.py``), `check_project`
(the input checks behind `geoloc-studio check`) and the job vocabulary `JobStatus`.
"""

from geoloc_studio.project.checks import Finding, check_project
from geoloc_studio.project.model import (
    JOB_STATUSES,
    SCHEMA_VERSION,
    TERMINAL_STATUSES,
    DriveInput,
    ForecastSettings,
    Inputs,
    JobStatus,
    MapBuild,
    MappingSettings,
    ProjectModel,
    RouteInput,
    Segment,
)
from geoloc_studio.project.project import PROJECT_FILE, Project, ProjectError

__all__ = [
    "JOB_STATUSES",
    "PROJECT_FILE",
    "SCHEMA_VERSION",
    "TERMINAL_STATUSES",
    "DriveInput",
    "Finding",
    "ForecastSettings",
    "Inputs",
    "JobStatus",
    "MapBuild",
    "MappingSettings",
    "Project",
    "ProjectError",
    "ProjectModel",
    "RouteInput",
    "Segment",
    "check_project",
]
