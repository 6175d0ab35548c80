"""Layering rules: only the app imports Textual, and `import geoloc_studio` stays light."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("open3d", "pycolmap", "geopandas", "cv2", "viser", "textual", "numba", "mcap")


def test_import_linter_contracts_hold():
    lint = Path(sys.executable).with_name("lint-imports")
    result = subprocess.run([str(lint), str(ROOT / "pyproject.toml")], cwd=ROOT,
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    assert f"Contracts: {len(contracts)} kept, 0 broken" in result.stdout


def _modules_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return {m.split(".")[0] for m in out.split()}


def test_package_import_pulls_in_no_heavy_library():
    loaded = _modules_after("import geoloc_studio, geoloc_studio.project, geoloc_studio.route")
    assert not loaded & set(HEAVY), loaded & set(HEAVY)


def test_cli_parser_pulls_in_no_heavy_library():
    loaded = _modules_after("from geoloc_studio.cli.main import build_parser; build_parser()")
    assert not loaded & set(HEAVY), loaded & set(HEAVY)


def test_no_textual_outside_the_app_package():
    # Belt and braces beside import-linter: also catches imports in string-built modules.
    offenders = [
        str(p.relative_to(ROOT))
        for p in (ROOT / "geoloc_studio").rglob("*.py")
        if "app" not in p.relative_to(ROOT / "geoloc_studio").parts[:1]
        and any(line.lstrip().startswith(("import textual", "from textual")) for line in p.read_text().splitlines())
    ]
    assert offenders == []


def test_every_entry_point_docs_architecture_lists_exists():
    import contextlib
    import importlib
    import re

    from geoloc_studio.cli.main import command_table

    rows = [line.split("|")[1:4] for line in (ROOT / "docs" / "architecture.md").read_text().splitlines()
            if line.startswith("| `")]
    assert len(rows) >= 10
    missing = []
    for package_cell, _domain, names_cell in rows:
        module = importlib.import_module(f"geoloc_studio.{package_cell.strip().strip('`')}")
        for name in re.findall(r"`([^`]+)`", names_cell):
            if name.startswith("geoloc-studio "):
                if name.split()[1] not in command_table():
                    missing.append(name)
                continue
            obj, path = module, module.__name__
            for part in name.split("."):
                path = f"{path}.{part}"
                if obj is not None and not hasattr(obj, part) and isinstance(obj, type(module)):
                    with contextlib.suppress(ImportError):
                        importlib.import_module(path)  # a submodule, e.g. cli.main
                obj = getattr(obj, part, None)
            if obj is None:
                missing.append(f"{module.__name__}.{name}")
    assert missing == []
