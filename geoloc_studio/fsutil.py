"""Safe file writes: atomic for regular files, in place for devices and FIFOs, never outside
the place the tool was told to write.

* :func:`atomic_write_bytes` / :func:`atomic_write_text`: a reader (or a crash) never sees a
  half-written file; a symlink is followed to its target (the link stays a link); a path that
  is not a regular file (a folder, a device, a socket) is refused, never replaced.
* :func:`write_output`: the file a user named on the command line: ``-`` is stdout, a
  character device or FIFO is written in place, a folder is a clear error.
* :func:`inside`: a path built from names read from files (segment ids, drive names), resolved
  and proved to lie inside a root before anything is written, moved or deleted there.
* :func:`file_lock`: an inter-process lock (``fcntl.flock``) for read-modify-write saves.
* :func:`replace_folder`: a finished folder swapped in atomically; :func:`sha256_file`.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import io
import os
import shutil
import stat
import sys
import tempfile
from pathlib import Path

from geoloc_studio.errors import InputError


def _os_problem(path: Path, exc: OSError, doing: str) -> InputError:
    reason = exc.strerror or str(exc)
    return InputError(f"{path}: cannot {doing} ({reason})", path)


def resolve_path(path: str | os.PathLike) -> Path:
    """``path`` made absolute with symlinks followed; a symlink loop is an :class:`InputError`."""
    path = Path(path)
    try:
        return path.resolve(strict=False)
    except (RuntimeError, OSError) as exc:  # RuntimeError: symlink loop (Python < 3.13)
        raise InputError(f"{path}: cannot be resolved (symlink loop or unreadable folder: {exc})", path) from None


def inside(root: str | os.PathLike, *parts: str) -> Path:
    """``root/parts...`` resolved, refused unless it lies inside ``root`` (also resolved).

    The parts come from files a user (or an attacker) can edit: a ``../`` or an absolute part,
    or a symlink leading out of ``root``, must never make the tool write elsewhere.
    """
    base = resolve_path(root)
    target = resolve_path(base.joinpath(*parts))
    if target != base and base not in target.parents:
        shown = "/".join(parts)
        raise InputError(f"{shown!r} leads outside {base} (to {target}): refused", base.joinpath(*parts))
    return target


def _target(path: Path) -> Path:
    """Where a write to ``path`` lands: a symlink's target (so the link stays a link)."""
    if path.is_symlink():
        return resolve_path(path)
    return path


def _write_target(path: str | os.PathLike, in_place_ok: bool) -> tuple[Path, os.stat_result | None, bool]:
    """Where a write to ``path`` lands (a symlink's target: the link stays a link), its ``stat``
    (None: nothing there yet) and whether it is a character device or FIFO to write in place
    (only when ``in_place_ok``). A folder, and anything else that is not a regular file, is
    refused: it is never replaced."""
    path = _target(Path(path))
    try:
        st = path.stat()
    except FileNotFoundError:
        return path, None, False
    except OSError as exc:
        raise _os_problem(path, exc, "write") from None
    if stat.S_ISREG(st.st_mode):
        return path, st, False
    if in_place_ok and (stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode)):
        return path, st, True
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{path}: is a folder; " + ("give a file name inside it" if in_place_ok
                                                     else "refusing to replace it"), path)
    kinds = "a regular file, a character device or a FIFO" if in_place_ok else "a regular file"
    raise InputError(f"{path}: is not {kinds}; refusing to write to it", path)


def _fsync_folder(folder: Path) -> None:
    dir_fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def _make_parent(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _os_problem(path.parent, exc, "create the folder") from None


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temp file in the same folder, fsync, then rename.

    The rename is atomic on POSIX within one file system, so ``path`` holds either the old
    content or the new, never a mix. Only a regular file (or nothing) is ever replaced.
    """
    with atomic_output(path, make_parents=True, in_place_ok=False) as f:
        f.write(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str | None = None):
    """Yield a temp path beside ``path`` for a library to write (GDAL, SQLite), then rename it over
    ``path`` once the block ends without error; on error the temp file goes and ``path`` is untouched.

    Refuses when ``path`` exists and is not a regular file (a device, FIFO or folder is never
    replaced); a symlinked file is written at its target.
    """
    path, _, _ = _write_target(path, in_place_ok=False)
    _make_parent(path)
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


def write_output(path: str | os.PathLike, data: str | bytes) -> None:
    """Write a user-named output: ``-`` = stdout, regular files atomically, devices/FIFOs in place.

    A folder, a block device or a socket is refused with an :class:`InputError`.
    """
    with atomic_output(path, make_parents=True) as f:
        f.write(data.encode("utf-8") if isinstance(data, str) else data)


def check_output(path: str | os.PathLike) -> None:
    """Refuse, before any work, an output path :func:`write_output` would refuse after it."""
    if str(path) == "-":
        return
    target, st, _ = _write_target(path, in_place_ok=True)
    if st is None:
        parent = target.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            raise InputError(f"{path}: cannot be created: {parent} is not a folder", Path(path))


def describe_output(path: str | os.PathLike) -> str:
    """How to name an output in a message ("stdout" for ``-``)."""
    return "stdout" if str(path) == "-" else str(path)


@contextlib.contextmanager
def file_lock(path: str | os.PathLike):
    """Hold an exclusive inter-process lock on the file ``path`` (created when missing).

    ``flock`` locks belong to the open file, so two threads of one process exclude each other
    too. The lock file is a separate file: the locked data file itself is replaced atomically
    (a new inode) on every save and could not carry the lock.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            raise InputError(f"{path.parent}: the folder is read-only; cannot save here "
                             f"({exc.strerror})", path.parent) from None
        raise _os_problem(path, exc, "create the lock file") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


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
def atomic_output(path: str | Path, binary: bool = True, make_parents: bool = False, in_place_ok: bool = True):
    """A file object for a user-named output ``path``, streamed and never half-written.

    ``-`` is stdout. A regular file (or nothing yet) gets a temp file beside it that replaces it
    only when the ``with`` block succeeds (a symlink is followed: the link stays a link). A
    character device or FIFO (``/dev/null``, a pipe) is written in place, never replaced
    (``in_place_ok=False``: refused). A folder, block device or socket is refused with an
    ``InputError`` before anything is written. A missing folder is an error unless ``make_parents``.
    """
    if str(path) == "-":
        sys.stdout.flush()
        if binary and not hasattr(sys.stdout, "buffer"):  # a captured or wrapped stdout
            out = io.BytesIO()
            yield out
            sys.stdout.write(out.getvalue().decode("utf-8"))
        else:
            out = sys.stdout.buffer if binary else sys.stdout
            yield out
            out.flush()
        sys.stdout.flush()
        return
    path, st, in_place = _write_target(path, in_place_ok)
    if in_place:
        try:
            with open(path, "ab" if binary else "a", **({} if binary else {"encoding": "utf-8"})) as f:
                yield f  # "a": a device or FIFO is never truncated nor replaced
        except OSError as exc:
            raise _os_problem(path, exc, "write") from None
        return
    if make_parents:
        _make_parent(path)
    elif not path.parent.is_dir():
        raise InputError(f"{path}: the folder {path.parent} does not exist", path)
    # mkstemp creates 0600 files; a saved file keeps its old mode, a new one follows the umask.
    mode = st.st_mode & 0o7777 if st is not None else 0o666 & ~current_umask()
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise _os_problem(path, exc, "write in its folder") from None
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
    _fsync_folder(path.parent)


def current_umask() -> int:
    """The process umask, read without changing it where Linux shows it.

    Setting and restoring it (the only portable way) briefly changes it for every thread, so a
    file another thread creates in that moment would get the wrong mode.
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:
        pass
    umask = os.umask(0o022)
    os.umask(umask)
    return umask
