"""geoloc-samples: the generators behind ``sample_projects/`` and their drives, outside the product.

- `geoloc_samples.urban_canyon`, `geoloc_samples.bilbao`: write the sample projects
  (``python -m geoloc_samples.urban_canyon --tle-dir DIR --out FOLDER``).
- `geoloc_samples.city`: the one `Building` type (a flat-roofed footprint) and its GeoJSON reader.
- `geoloc_samples.render`: the street renderer (OpenCV rasteriser over extruded footprints).
- `geoloc_samples.street_project`: the project file, route and MCAP drives of the small test streets
  (tests/mapping_fixtures.py, docs/qa_street_project.py).
- `geoloc_samples.drives`: the rendered MCAP drives; `geoloc-studio drive generate-sample` runs it
  (registered through the ``geoloc_studio.commands`` entry point, see `geoloc_samples.generate_sample`).

geoloc_studio never imports this package (an import-linter contract checks it).
"""

# The drives `geoloc_samples.drives.generate` writes; a project drive of one of these names can be regenerated.
DRIVE_NAMES = ("mapping", "qa", "clip_foxglove")
