"""The catalogue's counts by input kind (printed with ``pytest -s``), and the floor the issue set."""

from __future__ import annotations

import importlib
from pathlib import Path

from hostile_kit import KINDS, REGISTRY


def test_catalogue_counts_by_input_kind(capsys):
    for module in sorted(Path(__file__).parent.glob("test_hostile_*.py")):
        if module.stem != Path(__file__).stem:
            importlib.import_module(module.stem)  # registers its cases (once per process)
    total = sum(REGISTRY.values())
    with capsys.disabled():
        print("\nhostile-input catalogue, cases by input kind:")
        for kind in KINDS:
            print(f"  {kind:<15} {REGISTRY[kind]:4d}")
        print(f"  {'total':<15} {total:4d}")
    assert total >= 80
    assert all(REGISTRY[k] > 0 for k in KINDS), REGISTRY
