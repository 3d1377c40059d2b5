"""Atomic file writes: a temporary file in the target's folder, renamed over the target only when complete,
so a failure or a kill at any moment leaves the previous file intact; and the lock that makes one process the
only writer of a run folder.

A write goes through a symlink to its target (the link stays), and never replaces what is not a regular file
(a FIFO, a device, a folder): that is refused with [`NotRegularFile`][]. Results are written as strict JSON
([`write_json`][]: a number that is not finite, NaN where nothing was measured, is ``null``), which any JSON
reader parses. Also [`is_number`][], the test that a value read back from JSON is a number."""

from __future__ import annotations

import contextlib
import errno
import json
import math
import numbers
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def _usual_permissions(path: str) -> None:
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)  # mkstemp makes 0600


class NotRegularFile(OSError):
    """The output path names something that is not a regular file; mjrisk does not replace it."""


class FolderInUse(RuntimeError):
    """Another process holds the run folder's lock."""


def _target(path: Path) -> Path:
    """Where a write to ``path`` lands: through symlinks to their target; refused where that is not a regular file."""
    real = Path(os.path.realpath(path))
    if real.exists() and not real.is_file():
        raise NotRegularFile(f"refusing to write {path}: it is not a regular file"
                             + (f" (a link to {real})" if real != path.absolute() else ""))
    return real


def shown(value: Any, limit: int = 120) -> str:
    """``repr(value)`` for an error message, cut to about ``limit`` characters (a 50 MB value is not echoed)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text):,} characters)"


def is_number(v: object) -> bool:
    """A real number (an int or float, from JSON or numpy), not a bool (which JSON's true and false become)."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool)  # numpy registers its scalars (not np.bool_)


def check_unit(value: object, name: str, what: str = "") -> float:
    """``value``, a real number in ``[0, 1]`` (a risk bound: never a bool, a string, a complex number, an array or
    ``None``), as a float; a ``ValueError`` naming ``name`` otherwise."""
    if not (is_number(value) and 0.0 <= float(value) <= 1.0):  # NaN fails the comparison
        raise ValueError(f"{name}{f' ({what})' if what else ''} must be a number in [0, 1], got {shown(value)}")
    return float(value)


def check_output_file(path: str | os.PathLike, what: str = "") -> Path:
    """Before any work: ``path`` can be written (its folder exists; it is not a folder, FIFO or device). Errors
    start with ``what`` (a flag, say) where given. Returns the path."""
    path, prefix = Path(path), f"{what}: " if what else ""
    if not path.parent.is_dir():
        raise NotADirectoryError(f"{prefix}{path}: the folder {str(path.parent)!r} does not exist")
    if not os.access(path.parent, os.W_OK):  # a read-only file system or folder: said before the work
        raise PermissionError(f"{prefix}{path}: the folder {str(path.parent)!r} cannot be written")
    try:
        _target(path)
    except NotRegularFile as err:
        raise NotRegularFile(f"{prefix}{err}") from None
    return path


def _flush_to_disk(path: str) -> None:
    """``fsync`` the file: a write-back error (a full disk seen late, as on network file systems) is raised here."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """Yields a temporary path (same folder, same suffix) to write; it replaces ``path`` on success."""
    path = _target(Path(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix or ".tmp")
    os.close(fd)
    try:
        yield tmp
        _flush_to_disk(tmp)  # a write the disk could not take fails here, before the old file is replaced
        _usual_permissions(tmp)
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def atomic_write_text(text: str, path: str | os.PathLike) -> None:
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        f.write(text)


def strict_json(obj: Any) -> Any:
    """``obj`` with every float that is not finite (NaN, infinities) replaced by ``None``, in dicts, lists and
    tuples: JSON has no such numbers, and Python's ``NaN`` tokens break other readers (``jq``, JavaScript)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    return obj


def csv_cell(value: Any) -> str:
    """One CSV field: a float in full precision (``repr``), a value never measured (NaN) as an empty field, as
    [`strict_json`][] writes ``null``: a ``nan`` token parses as a float that no one measured."""
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def write_json(obj: Any, path: str | os.PathLike) -> None:
    """``obj`` as strict, indented JSON ([`strict_json`][]), written atomically."""
    atomic_write_text(json.dumps(strict_json(obj), indent=2, allow_nan=False) + "\n", path)


class FolderLock:
    """An exclusive OS lock (``flock``) on ``folder/.lock``, held while one process writes the folder; it dies with
    its process, so a killed writer leaves no stale lock, and [`release`][] removes the file, so a writer that
    stopped (finished, failed or interrupted) leaves nothing behind. A second holder is refused with
    [`FolderInUse`][] naming the process that holds it."""

    def __init__(self, folder: str | os.PathLike):
        self._fd: int | None = None  # first: __del__ of a lock whose folder could not be made releases nothing
        self.path = Path(folder) / ".lock"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while not self._acquire():  # the file we locked was removed by the holder before us: lock the new one
            pass
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)

    def _acquire(self) -> bool:
        """Open and lock ``.lock``; ``False`` where the name no longer is the file locked (a holder that released
        it removed it after we opened it), ``FolderInUse`` where another process holds it."""
        import fcntl

        # Never through a link, and only a regular file of its own: the lock truncates what it opens.
        flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK
        try:
            fd = os.open(self.path, flags, 0o644)
        except OSError as e:
            if e.errno not in (errno.ELOOP, errno.EISDIR, errno.ENXIO):  # permissions, a full disk: as they are
                raise
            raise NotRegularFile(f"refusing to lock {self.path}: it is not a regular file ({e.strerror})") from None
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_nlink > 1:  # a hard link would truncate the other name too
            os.close(fd)
            raise NotRegularFile(f"refusing to lock {self.path}: it is not a regular file of its own"
                                 + (" (a hard link)" if stat.S_ISREG(info.st_mode) else ""))
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise FolderInUse(f"{self.path.parent} is in use by another process (pid {holder}); one writer per run "
                              "folder: wait for it to finish or stop it") from None
        if not self._names(fd):
            os.close(fd)
            return False
        self._fd = fd
        return True

    def _names(self, fd: int) -> bool:
        """Whether ``.lock`` is still the file open as ``fd``."""
        try:
            now = os.stat(self.path, follow_symlinks=False)
        except FileNotFoundError:
            return False
        info = os.fstat(fd)
        return (now.st_dev, now.st_ino) == (info.st_dev, info.st_ino)

    def release(self) -> None:
        """Remove ``.lock`` and release the lock (idempotent). The file goes first, while it is held: a process
        that opened it meanwhile finds, once it locks it, that the name is gone, and locks a new file."""
        if self._fd is not None:
            if self._names(self._fd):
                with contextlib.suppress(OSError):  # a folder removed or read-only: the flock still goes
                    os.unlink(self.path)
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None

    def __del__(self) -> None:
        self.release()
