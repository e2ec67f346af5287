"""Writing output files: writers that cannot collide, and no complete file replaced by a bad one.

A recording is never written under its final name. Each writer of ``NAME.mcap``:

* takes the path's lock, :class:`OutputLock`: an exclusive ``flock`` on ``NAME.mcap.lock``, which
  holds the writer's pid. A second writer of the same path is refused at once
  (:class:`OutputBusyError`: "another run is writing NAME.mcap (pid N); use another -o"). The
  kernel lets go of the lock when its process ends, however it ends (``kill -9`` too), so a lock
  file left behind is never stale: the next writer simply takes it;
* writes its own partial file, ``NAME.mcap.<pid>-<hex>.partial`` (:func:`partial_path`), created
  with ``O_EXCL``, so no two writers ever share bytes even where ``flock`` is not available;
* renames it to ``NAME.mcap`` with one ``os.replace`` in the same folder when it is complete (after
  an ``fsync``): a reader sees the old file or the new one, never a mix.

Files other than recordings (``recover -o``, the report's tables and plots) go through
:func:`write_atomically` / :func:`atomic_path`: a temporary file in the target's folder, renamed
over the target when complete.

A write that the file system refuses (a full disk, a quota, permission denied, a read-only folder)
is an :class:`OutputError` with one line naming the file and saying what was kept
(:func:`write_failure`).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import glob
import os
import re
import secrets
import socket
from collections.abc import Callable, Iterator
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

from edlc.errors import EdlcError

__all__ = [
    "WRITE_ERRNOS",
    "OutputBusyError",
    "OutputError",
    "OutputLock",
    "atomic_path",
    "check_output_path",
    "creation_failure",
    "fsync_dir",
    "fsync_file",
    "is_write_error",
    "lock_path",
    "make_folder",
    "partial_files",
    "partial_path",
    "refused_writes",
    "write_atomically",
    "write_failure",
]

WRITE_ERRNOS = frozenset(
    {
        errno.ENOSPC,  # no space left on device
        errno.EDQUOT,  # disk quota exceeded
        errno.EFBIG,  # file too large
        errno.EROFS,  # read-only file system
        errno.EACCES,  # permission denied
        errno.EPERM,  # operation not permitted
        errno.EIO,  # input/output error
    }
)
"""The errors of a file system that refuses a write (what :func:`write_failure` explains)."""

_TOKEN = re.compile(r"\d+-[0-9a-f]{4}")


class OutputError(EdlcError):
    """An output file cannot be written: a bad path, another writer, or a refused write."""


class OutputBusyError(OutputError):
    """Another process is writing the same output file (it holds the path's lock)."""


def check_output_path(out: str | os.PathLike[str]) -> Path:
    """The final path of an output file, checked before any work is done.

    Raises:
        OutputError: An empty path, a directory, or a parent that is a file.
    """
    if str(out) in ("", "."):
        raise OutputError("output: an empty path (give a file name, e.g. -o runs/try.mcap)")
    path = Path(out)
    if path.is_dir():
        raise OutputError(f"{path}: is a directory (give a file name inside it)")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise OutputError(f"{path}: {parent} is a file, not a folder")
    return path


def partial_path(final: Path) -> Path:
    """A new partial file name of ``final``: ``NAME.<pid>-<4 hex>.partial`` in its folder."""
    final = Path(final)
    return final.with_name(f"{final.name}.{os.getpid()}-{secrets.token_hex(2)}.partial")


def partial_files(final: Path) -> list[Path]:
    """The partial files of ``final`` on disk, oldest first (``NAME.mcap.partial`` included).

    ``NAME.mcap.partial`` is the single partial file of edlc before writers had their own.
    """
    final = Path(final)
    found = []
    for path in final.parent.glob(glob.escape(final.name) + ".*.partial"):
        token = path.name[len(final.name) + 1 : -len(".partial")]
        if _TOKEN.fullmatch(token):
            found.append(path)
    legacy = final.with_name(final.name + ".partial")
    if legacy.exists():
        found.append(legacy)
    stamps = {}
    for path in found:
        with contextlib.suppress(OSError):  # gone meanwhile: its writer finished
            stamps[path] = path.stat().st_mtime
    return sorted(stamps, key=lambda p: (stamps[p], p.name))


def lock_path(final: Path) -> Path:
    """The lock file of ``final``: ``NAME.lock`` next to it."""
    final = Path(final)
    return final.with_name(final.name + ".lock")


def is_write_error(exc: BaseException) -> bool:
    """Whether ``exc`` is the file system refusing a write (:data:`WRITE_ERRNOS`)."""
    return isinstance(exc, OSError) and exc.errno in WRITE_ERRNOS


def _reason(exc: OSError) -> str:
    """``no space left on device``: the system's words for the errno.

    A library's own text (pyarrow's, say) tells the same at greater length.
    """
    if exc.errno:
        text = os.strerror(exc.errno)
    else:
        text = exc.strerror or " ".join(str(exc).split()) or type(exc).__name__
    return text[:1].lower() + text[1:]


def write_failure(final: Path, exc: OSError, kept: str) -> OutputError:
    """The one-line error of a refused write of ``final``: the file, why, and what was kept.

    Args:
        final: The file that was being written (its final name).
        exc: The error of the file system.
        kept: What is left, e.g. ``"nothing was written"`` or ``"the recording up to episode 3
            is in X.partial; recover it with: edlc recover X.partial -o X"``.
    """
    where = ""
    if exc.filename and Path(str(exc.filename)).name != Path(final).name:
        where = f" ({exc.filename})"
    return OutputError(f"{final}: {_reason(exc)}{where}; {kept}")


def creation_failure(final: Path, exc: OSError, folder: Path | None = None) -> OutputError:
    """The one-line error of an output that could not even be started (nothing was written)."""
    final = Path(final)
    where = folder if folder is not None else final.parent
    kept = (
        f"nothing was written ({final} is as it was)" if final.exists() else "nothing was written"
    )
    return OutputError(f"{final}: cannot write in {where or Path('.')}: {_reason(exc)}; {kept}")


def make_folder(final: Path) -> None:
    """Create the folder of ``final`` (and its parents).

    Raises:
        OutputError: The file system refused (see :func:`creation_failure`).
    """
    folder = Path(final).parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        if not is_write_error(exc):
            raise
        raise creation_failure(final, exc, Path(exc.filename or folder)) from None


@contextlib.contextmanager
def refused_writes(final: Path, kept: str = "nothing was written") -> Iterator[None]:
    """Turn a write the file system refuses inside the block into :func:`write_failure`.

    ``kept`` says what is left; ``(FINAL is as it was)`` is added when ``final`` exists.
    """
    try:
        yield
    except OSError as exc:
        if not is_write_error(exc):
            raise
        if Path(final).exists():
            kept += f" ({final} is as it was)"
        raise write_failure(final, exc, kept) from None


def fsync_file(path: Path) -> None:
    """Flush a written file's data to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: Path) -> None:
    """Flush a folder's entries (a create or a rename) to disk; skipped where unsupported."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot fsync a folder: the rename is still atomic
        pass
    finally:
        os.close(fd)


class OutputLock:
    """The exclusive lock of one output path while a process writes it (a context manager).

    The lock is an ``flock`` on :func:`lock_path`, a file holding ``pid host`` of the writer; it
    is taken without waiting. Where the file system has no ``flock`` the lock is skipped
    (:attr:`held` is false) and the writers' own partial files still keep them apart.

    Args:
        final: The output file.

    Raises:
        OutputBusyError: Another process holds the lock.
        OutputError: The lock file cannot be created (a read-only folder, ...).
    """

    def __init__(self, final: Path) -> None:
        self.final = Path(final)
        self.path = lock_path(self.final)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        """Whether this process holds the lock."""
        return self._fd is not None

    def __enter__(self) -> OutputLock:
        self.acquire()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()

    def acquire(self) -> None:
        """Take the lock (see the class)."""
        for _ in range(100):  # another writer removed the file between our open and our lock
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                if not is_write_error(exc):
                    raise
                raise creation_failure(self.final, exc) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _holder(fd)
                os.close(fd)
                raise OutputBusyError(
                    f"another run is writing {self.final}{holder}; use another -o "
                    "or wait for it to finish"
                ) from None
            except OSError as exc:  # no flock here (some network or FUSE file systems)
                os.close(fd)
                if exc.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EINVAL):
                    return
                raise
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # we locked a lock file its last holder had already removed
                os.close(fd)
                continue
            try:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()} {socket.gethostname()}\n".encode())
            except OSError:  # a full disk: the pid is only for the message of a second writer
                pass
            self._fd = fd
            return
        raise OutputBusyError(f"{self.path}: cannot take the lock of {self.final}; use another -o")

    def release(self) -> None:
        """Let go of the lock and remove its file (the next writer makes a new one)."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)  # still holding it: a waiting opener sees another inode
        os.close(self._fd)
        self._fd = None


def _holder(fd: int) -> str:
    """`` (pid N)`` (``on host H`` when it is another machine) from a lock file's text."""
    try:
        text = os.pread(fd, 200, 0).decode("utf-8", "replace").split()
    except OSError:
        return ""
    if not text or not text[0].isdigit():
        return ""
    host = f" on {text[1]}" if len(text) > 1 and text[1] != socket.gethostname() else ""
    return f" (pid {text[0]}{host})"


def _temp_path(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(2)}.tmp")


@contextlib.contextmanager
def atomic_path(
    path: str | os.PathLike[str], *, fsync: bool = True, kept: str | None = None
) -> Iterator[Path]:
    """A temporary path to write ``path`` through; renamed over ``path`` if the block succeeds.

    The temporary file (``.NAME.<pid>-<hex>.tmp`` in the same folder) is created with ``O_EXCL``
    before the block; the block writes it by name (e.g. ``frame.to_csv(tmp)``). On any error it
    is removed and ``path`` stays as it was.

    Args:
        path: The file to write.
        fsync: Flush the file and the folder entry to disk before and after the rename.
        kept: What the error of a refused write says was kept (default: nothing was written,
            and ``path`` is as it was).

    Raises:
        OutputError: The file system refused the write (``path`` is untouched).
    """
    target = Path(path)
    tmp = _temp_path(target)
    try:
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644))
            yield tmp
            if fsync:
                fsync_file(tmp)
            os.replace(tmp, target)
        finally:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    except OSError as exc:
        if not is_write_error(exc):
            raise
        if kept is None:
            kept = "nothing was written" + (f" ({target} is as it was)" if target.exists() else "")
        raise write_failure(target, exc, kept) from None
    if fsync:
        fsync_dir(target.parent)


def write_atomically(
    path: str | os.PathLike[str], write: Callable[[BinaryIO], object], *, fsync: bool = True
) -> None:
    """Write ``path`` with ``write(stream)`` through a temporary file (see :func:`atomic_path`).

    Raises:
        OutputError: The file system refused the write (``path`` is untouched).
    """
    with atomic_path(path, fsync=fsync) as tmp, open(tmp, "wb") as f:
        write(f)
