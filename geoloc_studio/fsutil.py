"""Atomic file writes and folder swaps (a reader, or a crash, never sees a half-written file or
folder), and the content hash of a file."""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import tempfile
from pathlib import Path

from geoloc_studio.errors import InputError


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temp file in the same folder, fsync, then rename.

    The rename is atomic on POSIX within one file system, so ``path`` holds either the old
    content or the new, never a mix.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # mkstemp creates 0600 files; a saved file keeps its old mode, a new one follows the umask.
    try:
        mode = path.stat().st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, mode)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_output(path: str | Path, suffix: str | None = None):
    """Yield a temp path beside ``path`` for a library to write (GDAL, SQLite), then rename it over
    ``path`` once the block ends without error; on error the temp file goes and ``path`` is untouched.

    Refuses when ``path`` exists and is not a regular file (a device, FIFO or folder is never
    replaced); a symlinked file is written at its target.
    """
    path = Path(path)
    if path.is_symlink():
        path = path.resolve()
    if path.exists() and not path.is_file():
        raise InputError(f"{path}: exists and is not a regular file; not replacing it", path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix if suffix is not None else path.suffix,
                               dir=path.parent)
    os.close(fd)
    os.unlink(tmp)  # libraries that create their file refuse an existing empty one (GeoPackage)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        for leftover in Path(tmp).parent.glob(Path(tmp).name + "*"):
            leftover.unlink(missing_ok=True)
        raise
def sha256_file(path: str | Path, chunk_bytes: int = 1 << 20) -> str:
    """Hex sha256 of a file's content, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk_bytes):
            h.update(block)
    return h.hexdigest()


def replace_folder(new: str | Path, dest: str | Path) -> None:
    """Put the finished folder ``new`` at ``dest`` (same parent folder), replacing an older one.

    The old folder is renamed aside first and removed only after ``new`` is in place, so
    ``dest`` is at every moment either the old folder or the new one. Refuses to replace
    anything at ``dest`` that is not a real folder (a file, a symlink): that is not ours.
    """
    new, dest = Path(new), Path(dest)
    old = None
    if dest.is_symlink() or (dest.exists() and not dest.is_dir()):
        raise InputError(f"{dest}: exists and is not a folder; not replacing it", dest)
    if dest.exists():
        old = dest.parent / f".{dest.name}.old-{os.getpid()}"
        os.replace(dest, old)
    try:
        os.replace(new, dest)
    except BaseException:
        if old is not None:
            os.replace(old, dest)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def atomic_output(path: str | Path, binary: bool = True):
    """A file object for a user-named output ``path``, streamed and never half-written.

    ``-`` is stdout. A regular file (or nothing yet) gets a temp file beside it that replaces it
    only when the ``with`` block succeeds (a symlink is followed: the link stays a link). A
    character device or FIFO (``/dev/null``, a pipe) is written in place, never replaced. A
    folder, block device or socket is refused with an ``InputError`` before anything is written.
    """
    import stat
    import sys

    from geoloc_studio.errors import InputError

    if str(path) == "-":
        out = sys.stdout.buffer if binary else sys.stdout
        yield out
        out.flush()
        return
    path = Path(path)
    if path.is_symlink():
        path = path.resolve()
    try:
        st = path.stat()
    except FileNotFoundError:
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):
        if stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode):
            with open(path, "ab" if binary else "a", **({} if binary else {"encoding": "utf-8"})) as f:
                yield f
            return
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise InputError(f"{path}: is {kind}; refusing to replace it", path)
    if not path.parent.is_dir():
        raise InputError(f"{path}: the folder {path.parent} does not exist", path)
    mode = st.st_mode & 0o7777 if st is not None else 0o666 & ~current_umask()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, mode)
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8", "newline": ""})) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def current_umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask
