"""ctrl+o: pick a project folder: the recent ones, a path typed with completion, or a folder tree."""

from __future__ import annotations

import os
from pathlib import Path

from textual import on
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.suggester import Suggester
from textual.widgets import DirectoryTree, Input, Label, OptionList
from textual.widgets.option_list import Option


def project_file_of(text: str) -> Path | None:
    """The project.toml a typed path names (the folder's, or the file itself); None if there is none."""
    p = Path(text.strip()).expanduser()
    if p.is_dir():
        p = p / "project.toml"
    return p if p.name == "project.toml" and p.is_file() else None


class PathSuggester(Suggester):
    """Completes the last part of a typed path to a folder (or a file when ``files``) that exists."""

    def __init__(self, files: bool = False) -> None:
        super().__init__(use_cache=False, case_sensitive=True)
        self.files = files

    async def get_suggestion(self, value: str) -> str | None:
        if not value:
            return None
        typed = Path(value).expanduser()
        folder, stem = (typed, "") if value.endswith(os.sep) else (typed.parent, typed.name)
        try:
            names = sorted(e.name + (os.sep if e.is_dir() else "") for e in os.scandir(folder)
                           if e.name.startswith(stem) and not e.name.startswith(".") and (self.files or e.is_dir()))
        except OSError:
            return None
        if not names or names[0].rstrip(os.sep) == stem:
            return None
        return value + names[0][len(stem):]


class FolderTree(DirectoryTree):
    def filter_paths(self, paths):
        return [p for p in paths if not p.name.startswith(".") and p.is_dir()]


class OpenProjectScreen(ModalScreen[Path | None]):
    """Dismisses with the chosen project folder, or None (escape)."""

    CSS_PATH = "open_project.tcss"
    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, start: Path, recent: list[Path], title: str = "Open project") -> None:
        super().__init__()
        self.start, self.recent, self.title_text = start, recent, title
        self.recent_list = OptionList(*[Option(str(p), id=str(i)) for i, p in enumerate(recent)], id="open-recent")
        self.path_input = Input(str(start) + os.sep, id="open-path", suggester=PathSuggester(),
                                placeholder="a project folder (or its project.toml)")
        self.folders = FolderTree(start if start.is_dir() else Path.home(), id="open-tree")
        self.error = Label("", id="open-error", markup=False)  # it repeats typed paths: "[/x]" is no markup

    def compose(self) -> ComposeResult:
        with Vertical(id="open-box"):
            yield Label(self.title_text, id="open-title")
            if self.recent:
                yield Label("recent projects (↑/↓, Enter opens)", classes="open-label")
                yield self.recent_list
            yield Label("folder (→ completes, Enter opens)", classes="open-label")
            yield self.path_input
            yield self.error
            yield self.folders
            yield Label("tab moves between the lists, escape cancels", id="open-hint")

    def on_mount(self) -> None:
        self.path_input.focus()
        self.path_input.cursor_position = len(self.path_input.value)

    def _try(self, text: str) -> None:
        if project_file_of(text) is None:
            self.error.update(f"no project.toml in {text.strip()}: pick a project folder")
            return
        self.dismiss(Path(text.strip()).expanduser())

    @on(Input.Submitted, "#open-path")
    def _submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self._try(event.value)

    @on(OptionList.OptionSelected, "#open-recent")
    def _recent(self, event: OptionList.OptionSelected) -> None:
        self._try(str(self.recent[int(event.option.id)]))

    @on(DirectoryTree.DirectorySelected)
    def _folder(self, event: DirectoryTree.DirectorySelected) -> None:
        self.path_input.value = str(event.path) + os.sep
        if project_file_of(str(event.path)) is not None:
            self.error.update(f"{event.path.name} is a project: Enter in the folder field opens it")
        else:
            self.error.update("")

    def action_cancel(self) -> None:
        self.dismiss(None)
