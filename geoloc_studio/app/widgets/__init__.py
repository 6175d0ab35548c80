"""Widgets of the studio; each loads the ``.tcss`` file beside it as its default CSS."""

from pathlib import Path


def css_beside(module_file: str) -> str:
    """The text of the ``.tcss`` file next to a module (its DEFAULT_CSS)."""
    path = Path(module_file).with_suffix(".tcss")
    return path.read_text(encoding="utf-8") if path.exists() else ""
