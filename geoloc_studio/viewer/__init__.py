"""The browser 3D viewer: map packs, keyframes, QA poses, route modes, DSM surface and sky rays.

The scene is built by plain-Python modules over numpy (``scene``, ``lod``, ``colours``,
``surface``, ``sky``); only ``server`` imports viser and only ``browser`` imports playwright.
"""

from geoloc_studio.viewer.launch import ViewerService, open_viewer, screenshot
from geoloc_studio.viewer.lod import allocate
from geoloc_studio.viewer.scene import Scene, build_scene
from geoloc_studio.viewer.server import Viewer
from geoloc_studio.viewer.sky import sky_rays
from geoloc_studio.viewer.surface import surface_mesh

__all__ = ["Scene", "Viewer", "ViewerService", "allocate", "build_scene", "open_viewer", "screenshot", "sky_rays",
           "surface_mesh"]
