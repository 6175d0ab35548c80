"""Export the mode layer and the evidence behind it: GeoPackage, GeoJSON, KML, CSV, Lanelet2,
an Autoware map folder, and a verified bundle of the map packs.

Formats are entry points of the group ``geoloc_studio.exporters`` (the built-in ones too), so a
plugin adds a format by declaring one. :func:`export_project` writes one format;
:func:`import_bundle` unpacks a bundle after verifying every member.
"""

from geoloc_studio.export.api import ExportResult, OutputRefused, export_project
from geoloc_studio.export.bundle import BundleError, import_bundle
from geoloc_studio.export.context import ExportContext, MissingInput, Stretch
from geoloc_studio.export.registry import Exporter, UnknownFormat, exporters, get_exporter

__all__ = ["BundleError", "ExportContext", "ExportResult", "Exporter", "MissingInput", "OutputRefused", "Stretch",
           "UnknownFormat", "export_project", "exporters", "get_exporter", "import_bundle"]
