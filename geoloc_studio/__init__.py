"""geoloc_studio: where will GNSS fail along a route, and what visual map is needed there.

Importing the package is cheap on purpose: open3d, pycolmap, geopandas and Textual are imported
by the modules that use them, never here.
"""

__version__ = "0.1.0"
