"""Recorded drives: streaming MCAP reading and decoding, inspection, route matching, coverage.

Entry points: :func:`open_drive` (``DriveReader``), :func:`drive_info` / :func:`scan_drive`,
:func:`match_to_route`, :func:`project_coverage`. Importing this package pulls in no heavy
library; ``mcap`` and its decoders load on first read.
"""

from geoloc_studio.drives.coverage import SegmentCoverage, match_to_route, project_coverage
from geoloc_studio.drives.info import DriveInfo, drive_info, format_info, scan_drive
from geoloc_studio.drives.reader import CameraInfoMsg, DriveReader, GnssFix, ImageMsg, ImuMsg, open_drive

__all__ = ["CameraInfoMsg", "DriveInfo", "DriveReader", "GnssFix", "ImageMsg", "ImuMsg", "SegmentCoverage",
           "drive_info", "format_info", "match_to_route", "open_drive", "project_coverage", "scan_drive"]
