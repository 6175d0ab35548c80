"""QA of a project's visual maps and of its forecast: map packs, coverage, point density,
relocalisation of a second drive, the forecast against the drives' own GNSS, verdicts; rendered
as HTML, Markdown and JSON.

Entry points: :func:`build_report` (-> :class:`QaReport`) and :func:`write_report`.
"""

from geoloc_studio.qa.config import QaConfig
from geoloc_studio.qa.report import QaReport, SegmentQa, build_report, report_paths, write_report

__all__ = ["QaConfig", "QaReport", "SegmentQa", "build_report", "report_paths", "write_report"]
