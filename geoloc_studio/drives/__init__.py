"""Recorded drives: streaming MCAP reading and decoding, inspection, route matching, coverage.

Entry points: :func:`open_drive` (``DriveReader``), :func:`drive_info` / :func:`scan_drive`,
:func:`inspect_project_drives` / :func:`add_drive` (the project's drives), :func:`project_coverage`
(placement on the route is `geoloc_studio.route.geometry`'s). Importing this package pulls in no heavy
library; ``mcap`` and its decoders load on first read.
"""

from geoloc_studio.drives.coverage import SegmentCoverage, project_coverage
from geoloc_studio.drives.info import DriveInfo, drive_info, format_info, scan_drive
from geoloc_studio.drives.project_drives import ProjectDrive, add_drive, inspect_project_drives
from geoloc_studio.drives.reader import CameraInfoMsg, DriveReader, GnssMsg, ImageMsg, ImuMsg, open_drive

__all__ = ["CameraInfoMsg", "DriveInfo", "DriveReader", "GnssMsg", "ImageMsg", "ImuMsg", "ProjectDrive",
           "SegmentCoverage", "add_drive", "drive_info", "format_info", "inspect_project_drives", "open_drive",
           "project_coverage", "scan_drive"]
