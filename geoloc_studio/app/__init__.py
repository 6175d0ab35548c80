"""The Textual app (the only package that imports textual): ``GeolocApp`` in ``studio``."""
