"""The browser 3D viewer: map packs, keyframes, QA poses, route modes, DSM surface and sky rays.

The scene is built by plain-Python modules over numpy (``scene``, ``lod``, ``colours``,
``surface``, ``sky``); only ``server`` imports viser and only ``browser`` imports playwright.
"""
