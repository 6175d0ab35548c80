"""The `geoloc-studio` command line: one module per command (see `geoloc_studio.cli.main`)."""
