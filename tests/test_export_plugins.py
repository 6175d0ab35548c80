"""Export formats come through the `geoloc_studio.exporters` entry-point group: the built-in ones
(declared in pyproject.toml) and a plugin's, installed as a real distribution on sys.path; a
plugin that fails to import is reported and skipped."""

from __future__ import annotations

import sys
from importlib.metadata import entry_points

import pytest

from geoloc_studio.cli.main import main
from geoloc_studio.export import Exporter, exporters
from geoloc_studio.plugins import EXPORTERS, _group, load_group

BUILT_IN = {"autoware", "bundle", "csv", "geojson", "gpkg", "kml", "lanelet2"}

PLUGIN = '''
from geoloc_studio.export import Exporter


def write(ctx, out, options):
    for st in ctx.stretches:
        out.write(f"{st.id} {st.mode} {st.start_m:.1f} {st.end_m:.1f} {options.get('unit', 'm')}\\n")
    return [f"wrote {len(ctx.stretches)} lines"]


EXPORTER = Exporter(name="plain", description="one line per stretch", write=write, suffix=".txt")
'''


def test_built_in_formats_use_the_entry_point_group():
    declared = {ep.name: ep.value for ep in entry_points(group=EXPORTERS)}
    assert set(declared) >= BUILT_IN
    assert all(declared[n].startswith("geoloc_studio.export.") for n in BUILT_IN)
    found, broken = exporters()
    assert set(found) >= BUILT_IN and not broken
    assert all(isinstance(e, Exporter) and e.name == n for n, e in found.items())


@pytest.fixture
def plugin_path(tmp_path, monkeypatch):
    """Two distributions on sys.path: a working exporter and one whose module does not import."""
    (tmp_path / "plain_export.py").write_text(PLUGIN)
    (tmp_path / "broken_export.py").write_text("import no_such_module_anywhere\n")
    for dist, name, value in (("plain_export", "plain", "plain_export:EXPORTER"),
                              ("broken_export", "broken", "broken_export:EXPORTER")):
        info = tmp_path / f"{dist}-0.1.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
        (info / "entry_points.txt").write_text(f"[{EXPORTERS}]\n{name} = {value}\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    _group.cache_clear()
    yield tmp_path
    _group.cache_clear()
    for mod in ("plain_export", "broken_export"):
        sys.modules.pop(mod, None)


def test_plugin_format_and_broken_plugin(plugin_path, capsys):
    loaded, problems = load_group(EXPORTERS)
    assert "plain" in loaded and "broken" in problems and "no_such_module_anywhere" in problems["broken"]
    assert main(["export", "--list-formats"]) == 0
    out = capsys.readouterr().out
    assert "plain      one line per stretch [text file, -o - ok]" in out
    assert "broken     BROKEN plugin, skipped: broken_export:EXPORTER: ModuleNotFoundError" in out
    assert main(["export", "x", "--format", "broken", "-o", "-"]) == 2
    assert "the exporter plugin 'broken' failed to load" in capsys.readouterr().err


def test_plugin_exporter_writes_a_project(plugin_path, tmp_path, capsys):
    from export_fixtures import SETS, forecast, make_project

    if not SETS:
        pytest.skip("shared element sets not present")
    root = tmp_path / "proj"
    make_project(root, "EPSG:32630", 699000.0, 5710000.0)  # UTM 30N: the working CRS is already Autoware's kind
    forecast(root)
    capsys.readouterr()
    assert main(["export", str(root), "--format", "plain", "-o", "-", "--option", "unit=metres"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("gnss-001 gnss 0.0 ") and lines[0].endswith(" metres")
    assert any(" visual " in line for line in lines)
