"""Load (parse -> migrate -> validate) and save (atomic, comment-preserving) a project folder."""

from __future__ import annotations

import difflib
import os
import tomllib
from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from geoloc_studio.errors import GeolocError
from geoloc_studio.fsutil import atomic_write_bytes, atomic_write_text, file_lock, inside, resolve_path
from geoloc_studio.project.merge import merge3
from geoloc_studio.project.model import CRS_LATER, SCHEMA_VERSION, ProjectModel
from geoloc_studio.project.schema import BaseModel, ValidationError

if TYPE_CHECKING:
    import tomlkit

PROJECT_FILE = "project.toml"
LOCK_FILE = ".project.toml.lock"
CACHE_DIR = "cache"


class ProjectError(GeolocError):
    """The project file is missing, unparsable, from an unknown schema version, or invalid.

    ``problems`` holds one line per bad value, each ``key.path = value: rule``.
    """

    def __init__(self, path: Path, problems: list[str]):
        self.problems = problems
        lines = [f"{path}: {p}" for p in problems]
        super().__init__("\n".join(lines) if len(lines) > 1 else lines[0], path)


# ---------------------------------------------------------------- migration
# MIGRATIONS[n] turns a schema-n document into a schema-(n+1) document, in place.
# Only v1 exists so far; the next schema adds its step here and bumps SCHEMA_VERSION.
MIGRATIONS: dict[int, Callable[[dict], None]] = {}


def migrate(doc: dict, path: Path) -> dict:
    version = doc.get("schema_version")
    if version is None:
        raise ProjectError(path, [f"schema_version is missing: add 'schema_version = {SCHEMA_VERSION}' at the top"])
    if not isinstance(version, int) or version < 1:
        raise ProjectError(path, [f"schema_version = {version!r}: must be a whole number >= 1"])
    if version > SCHEMA_VERSION:
        raise ProjectError(
            path,
            [f"schema_version = {version}: this file is from a newer geoloc-studio "
             f"(this one reads up to {SCHEMA_VERSION}); upgrade geoloc-studio"],
        )
    while version < SCHEMA_VERSION:
        MIGRATIONS[version](doc)
        version += 1
        doc["schema_version"] = version
    return doc


# ---------------------------------------------------------------- validation messages
def _fmt_loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _fmt_value(value: Any) -> str:
    if isinstance(value, datetime):
        return value.isoformat()
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, (dict, list)):
        text = repr(value)
        return text if len(text) < 60 else text[:57] + "..."
    return str(value)


def _lookup(doc: Any, loc: tuple) -> tuple[bool, Any]:
    node = doc
    for part in loc:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return False, None
    return True, node


def _unknown_keys(data: Any, model: type[BaseModel], prefix: tuple) -> list[str]:
    """Unknown keys with a did-you-mean, found by walking the document against the schema."""
    if not isinstance(data, dict):
        return []
    problems = []
    fields = model.model_fields
    for key, value in data.items():
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=1, cutoff=0.6)
            hint = f" (did you mean '{close[0]}'?)" if close else f" (known keys: {', '.join(fields)})"
            problems.append(f"{_fmt_loc((*prefix, key))}: unknown key{hint}")
            continue
        sub = _submodel(fields[key].annotation)
        if sub is None:
            continue
        if isinstance(value, list):
            for i, item in enumerate(value):
                problems += _unknown_keys(item, sub, (*prefix, key, i))
        else:
            problems += _unknown_keys(value, sub, (*prefix, key))
    return problems


def _submodel(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _submodel(arg)
        if found is not None:
            return found
    return None


def _messages(exc: ValidationError, doc: dict) -> list[str]:
    out = []
    for err in exc.errors():
        if err["type"] == "extra_forbidden":
            continue  # reported by _unknown_keys with a suggestion
        loc = tuple(err["loc"])
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "missing":
            out.append(f"{_fmt_loc(loc)}: is required but missing")
            continue
        found, value = _lookup(doc, loc)
        where = _fmt_loc(loc)
        if found and not isinstance(value, dict) and loc:
            out.append(f"{where} = {_fmt_value(value)}: {msg}")
        elif where:
            out.append(f"{where}: {msg}")
        else:
            out.append(msg)
    return out


def validate(doc: dict, path: Path, *, crs_later: bool = False) -> ProjectModel:
    """The model of ``doc`` or a :class:`ProjectError` listing every problem; ``crs_later``: all but
    PROJ's check of the CRS (``Project.check_crs`` makes it)."""
    problems = _unknown_keys(doc, ProjectModel, ())
    try:
        model = ProjectModel.model_validate(doc, context={CRS_LATER: True} if crs_later else None)
    except ValidationError as exc:
        if crs_later:
            return validate(doc, path)  # it fails anyway: name every problem at once, the CRS's too
        raise ProjectError(path, problems + _messages(exc, doc)) from None
    if problems:
        if crs_later:
            return validate(doc, path)
        raise ProjectError(path, problems)
    return model


# ---------------------------------------------------------------- comment-preserving sync
def _sync(container: Any, data: dict) -> None:
    """Write ``data`` into a tomlkit container, touching only what changed.

    Unchanged values keep their formatting and comments; keys the model no longer has are
    removed; new keys are appended in model order.
    """
    from tomlkit.items import AoT, Table

    for key in [k for k in container if k not in data]:
        del container[key]
    for key, value in data.items():
        if key in container:
            current = container[key]
            if isinstance(value, dict) and isinstance(current, (Table, dict)) and not _is_inline(current):
                _sync(current, value)
                continue
            if isinstance(value, list) and isinstance(current, AoT):
                _sync_aot(current, value)
                continue
            if _plain(current) == value:
                continue
        container[key] = _item(value)


def _sync_aot(aot: tomlkit.items.AoT, rows: list[dict]) -> None:
    while len(aot) > len(rows):
        del aot[len(aot) - 1]
    for i, row in enumerate(rows):
        if i < len(aot):
            _sync(aot[i], row)
        else:
            aot.append(_item(row))


def _is_inline(item: Any) -> bool:
    from tomlkit.items import InlineTable

    return isinstance(item, InlineTable)


def _plain(item: Any) -> Any:
    return item.unwrap() if hasattr(item, "unwrap") else item


def _item(value: Any) -> Any:
    import tomlkit

    if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        aot = tomlkit.aot()
        for row in value:
            aot.append(_item(row))
        return aot
    if isinstance(value, dict):
        table = tomlkit.table()
        for k, v in value.items():
            if isinstance(v, dict) and k in ("stats", "topics"):
                inline = tomlkit.inline_table()
                inline.update(v)
                table[k] = inline
            else:
                table[k] = _item(v)
        return table
    return value


def _dump(model: ProjectModel) -> dict:
    # Only what the file said or the user set: an untouched file saves byte for byte.
    data = model.model_dump(mode="python", exclude_none=True, exclude_unset=True)
    # Empty optional collections clutter a hand-edited file; the model restores them.
    for key in ("segments", "map_builds"):
        if not data.get(key):
            data.pop(key, None)
    if not data.get("inputs", {}).get("drives"):
        data["inputs"].pop("drives", None)
    for drive in data.get("inputs", {}).get("drives", []):
        if not drive.get("topics"):
            drive.pop("topics", None)
    for row in data.get("map_builds", []):
        if not row.get("stats"):
            row.pop("stats", None)
    return data


# ---------------------------------------------------------------- the project handle
class Project:
    """A project folder: its validated model, its paths and its cache.

    >>> p = Project.load("sample_projects/urban_canyon")
    >>> p.model.forecast.azimuth_step_deg
    2.0
    """

    def __init__(self, root: Path, model: ProjectModel, document: tomlkit.TOMLDocument | None = None,
                 text: str | None = None):
        self.root = resolve_path(root)
        self.model = model
        # The comment-preserving document (tomlkit) is parsed from ``text`` only when a save needs
        # it: loading reads the values with tomllib, as tomlkit's import and parse cost every open
        # (the app's first start waits for it) about 10 ms of CPU.
        self._doc = document
        self._doc_text = text
        # What the file held when this handle read or last wrote it: the base of the three-way
        # merge that keeps another process's save (see :meth:`save`).
        self._base = _dump(model)
        self._base_text = text
        self.crs_checked = True  # False from load(crs_later=True) until check_crs()

    @property
    def _document(self) -> tomlkit.TOMLDocument:
        if self._doc is None:
            self._doc = _document_of(self._doc_text, self.file)
        return self._doc

    def _read_from(self, text: str, model: ProjectModel) -> None:
        """This handle now holds ``text`` (as read from the file) and its ``model``."""
        self.model, self._doc, self._doc_text = model, None, text
        self._base, self._base_text = _dump(model), text

    @property
    def file(self) -> Path:
        return self.root / PROJECT_FILE

    @property
    def text(self) -> str | None:
        """The project file's text as this handle last read or wrote it (None: neither yet)."""
        return self._base_text

    @property
    def cache_dir(self) -> Path:
        path = inside(self.root, CACHE_DIR)
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise GeolocError(f"{path}: cannot create the cache folder ({exc.strerror or exc})", path) from None
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, *, crs_later: bool = False) -> Project:
        """The project at ``path`` (a folder or its ``project.toml``), parsed, migrated and validated.

        ``crs_later``: every rule but PROJ's check of the CRS (importing pyproj and looking the CRS up
        cost the app's first full screen 0.05 s); the caller then calls :meth:`check_crs` before it
        computes or saves anything (``crs_checked`` says whether it has).
        """
        path = Path(path)
        file = path if path.suffix == ".toml" else path / PROJECT_FILE
        resolve_path(file)  # a symlink loop is reported, not a traceback
        if not file.exists():
            hint = "" if path.suffix == ".toml" else f"; create one with `geoloc-studio new {path}`"
            raise ProjectError(file, [f"no project file at {file}{hint}"])
        if file.is_dir():
            raise ProjectError(file, [f"{file} is a folder, not a project file"])
        text = _read_text(file)
        project = cls(file.parent, _parse(text, file, crs_later), text=text)
        project.crs_checked = not crs_later
        return project

    def check_crs(self) -> None:
        """PROJ's check of the CRS that ``load(crs_later=True)`` left out; raises the same
        :class:`ProjectError` that ``load`` would have raised."""
        if not self.crs_checked:
            validate(self._base, self.file)
            self.crs_checked = True

    def resolve(self, rel_path: str | os.PathLike) -> Path:
        """The absolute path of a path stored in the project file."""
        return resolve_path(self.root / rel_path)

    def relative(self, path: str | os.PathLike) -> str:
        """How the project file stores ``path``: relative to the project folder (POSIX slashes) when it
        lies inside it, else absolute, so that moving the project folder keeps it valid."""
        return stored_path(path, self.root)

    def outside(self, rel_path: str) -> bool:
        """Whether a stored input path lies outside the project folder."""
        target = self.resolve(rel_path)
        return target != self.root and self.root not in target.parents

    def to_toml(self) -> str:
        # Re-validate so that nothing invalid (set through a mutable list) is ever written.
        model = validate(_dump(self.model), self.file)
        import tomlkit

        _sync(self._document, _dump(model))
        return tomlkit.dumps(self._document)

    def changed_on_disk(self) -> bool:
        """Whether another process (or an editor) saved the project file since this handle read it."""
        try:
            return _read_text(self.file) != self._base_text
        except ProjectError:
            return True

    def disk_changes(self) -> list[str]:
        """The keys another program changed in the project file since this handle read it (empty
        when nothing did); ``["(unreadable)"]`` when the file cannot be read or validated now."""
        try:
            text = _read_text(self.file)
            if text == self._base_text:
                return []
            disk_model = _parse(text, self.file)
        except ProjectError:
            return ["(unreadable)"]
        _, _, taken = merge3(self._base, self._base, _dump(disk_model))
        return taken

    def merge_from_disk(self) -> list[str]:
        """Take in what was saved on disk since this handle read it, keeping this handle's own
        changes; return the keys that came from disk. Raises :class:`ProjectError` naming each key
        changed on both sides differently (nothing is changed then)."""
        text = _read_text(self.file)
        if text == self._base_text:
            return []
        disk_model = _parse(text, self.file)
        theirs = _dump(disk_model)
        ours = _dump(self.model)
        merged, conflicts, taken = merge3(self._base, ours, theirs)
        if conflicts:
            raise ProjectError(self.file, [
                f"{key}: changed here and, meanwhile, on disk by another program; nothing saved. "
                "Reload the project (your change is lost) or redo the other change" for key in conflicts])
        model = validate(merged, self.file)
        # The disk's document (its comments and layout), the merged values synced into it at save.
        self._read_from(text, disk_model)
        self.model = model
        return taken

    def reload(self) -> None:
        """Drop this handle's unsaved changes and read the file again."""
        text = _read_text(self.file)
        self._read_from(text, _parse(text, self.file))

    def save(self) -> list[str]:
        """Write ``project.toml`` atomically; the previous version is kept as ``project.toml.bak``.

        Read-modify-write under an inter-process lock: whatever another process saved since this
        handle read the file is merged in first (returned: the keys taken from disk); a value
        changed on both sides is refused with a :class:`ProjectError`, nothing written. A
        symlinked project file is written through to its target.
        """
        self.to_toml()  # an invalid model is refused before the lock is taken
        with file_lock(self.root / LOCK_FILE):
            taken = self.merge_from_disk() if self.file.exists() and self._base_text is not None else []
            text = self.to_toml()
            if self.file.exists():
                previous = self.file.read_bytes()
                if previous == text.encode("utf-8"):
                    self._base, self._base_text = _dump(self.model), text
                    return taken
                atomic_write_bytes(self.file.with_name(PROJECT_FILE + ".bak"), previous)
            atomic_write_text(self.file, text)
            self._base, self._base_text = _dump(self.model), text
        return taken


def stored_path(path: str | os.PathLike, root: Path) -> str:
    """``path`` as a project file stores it: relative inside ``root``, absolute outside."""
    target = resolve_path(path)
    root = resolve_path(root)
    if target == root or root in target.parents:
        return Path(os.path.relpath(target, root)).as_posix()
    return target.as_posix()


def _read_text(file: Path) -> str:
    try:
        return file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ProjectError(file, [f"cannot read: {reason}"]) from None


def _parse(text: str, file: Path, crs_later: bool = False) -> ProjectModel:
    try:
        plain = tomllib.loads(text)
    except (ValueError, OverflowError) as exc:  # (TOMLDecodeError is a ValueError)
        raise ProjectError(file, [f"not valid TOML: {exc}"]) from None
    plain = migrate(plain, file)
    return validate(plain, file, crs_later=crs_later)


def _document_of(text: str | None, file: Path) -> tomlkit.TOMLDocument:
    """The comment-preserving document of ``text`` (an empty one for None: a new project)."""
    import tomlkit
    from tomlkit.exceptions import ParseError

    if text is None:
        return tomlkit.document()
    try:
        return tomlkit.parse(text)
    except (ParseError, ValueError, OverflowError) as exc:  # tomlkit raises ValueError on some bad dates
        raise ProjectError(file, [f"not valid TOML: {exc}"]) from None
