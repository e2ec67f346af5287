"""Crash-safe file operations of the registry: atomic writes, published directories, a lock.

* :func:`atomic_write_bytes` writes a temp file in the target's directory, fsyncs it and
  ``os.replace``-s it over the target (then fsyncs the directory): readers see the old or the new
  content, never a mix.
* :func:`publish_dir` makes a fully written temp directory visible under its final name with one
  ``rename``, refusing an existing target (versions are immutable).
* :class:`RegistryLock` is an exclusive ``fcntl.flock`` on ``<root>/.lock`` (reentrant within a
  :class:`RegistryLock` object), taken by every writer; readers need no lock.
* Temp names start with ``.tmp-``; readers ignore them and writers remove leftovers of killed
  processes while holding the lock (a live writer holds the lock, so any leftover is stale).
* A write the file system refuses (a full disk, a read-only folder) is one
  :class:`~edlc.record.output.OutputError` line naming the file and saying what was kept; a
  version whose files could not be written is removed at once (nothing is published).

Test hook: ``EDLC_REGISTRY_TEST_PAUSE="point:seconds[,point:seconds]"`` makes :func:`pause`
print ``edlc-registry-paused <point>`` to stderr and sleep at that point (``version-written``:
a version's temp directory is complete but not yet renamed; ``aliases-written``: the new
``aliases.json`` temp file is written but not yet in place), so a test can SIGKILL a writer there.
"""

from __future__ import annotations

import contextlib
import fcntl
import getpass
import json
import os
import shutil
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from edlc.lifecycle.registry.model import (
    ImmutableVersionError,
    RegistryCorruptError,
    RegistryLockedError,
)
from edlc.record.output import refused_writes

__all__ = [
    "PAUSE_ENV",
    "TEMP_PREFIX",
    "RegistryLock",
    "append_jsonl",
    "atomic_write_bytes",
    "clean_temp",
    "default_creator",
    "dumps_json",
    "fsync_dir",
    "make_temp_dir",
    "pause",
    "publish_dir",
    "read_json",
    "read_jsonl",
    "write_json",
    "write_new_file",
]

TEMP_PREFIX = ".tmp-"
PAUSE_ENV = "EDLC_REGISTRY_TEST_PAUSE"
READONLY = 0o444
FILE_MODE = 0o644
DIR_MODE = 0o755


def default_creator() -> str:
    """``user@host`` of this process (the default ``created_by``)."""
    try:
        user = getpass.getuser()
    except (KeyError, OSError):
        user = f"uid{os.getuid()}"
    return f"{user}@{socket.gethostname()}"


def fsync_dir(path: Path) -> None:
    """Flush a directory entry change (create/rename) to disk."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def pause(point: str) -> None:
    """Sleep at a named point if ``EDLC_REGISTRY_TEST_PAUSE`` asks for it (tests only)."""
    spec = os.environ.get(PAUSE_ENV, "")
    for item in filter(None, (s.strip() for s in spec.split(","))):
        name, _, seconds = item.partition(":")
        if name == point:
            sys.stderr.write(f"edlc-registry-paused {point}\n")
            sys.stderr.flush()
            time.sleep(float(seconds or 60))


def atomic_write_bytes(
    path: Path, data: bytes, *, readonly: bool = False, pause_point: str | None = None
) -> None:
    """Replace ``path`` with ``data`` atomically (temp file + fsync + ``os.replace``).

    Args:
        path: Target file.
        data: New content.
        readonly: Make the file read-only (mode 0444).
        pause_point: Test-hook point between writing the temp file and the replace.
    """
    path = Path(path)
    with refused_writes(path):
        fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{path.name}-", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, READONLY if readonly else FILE_MODE)  # mkstemp makes 0600
            if pause_point:
                pause(pause_point)
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
        fsync_dir(path.parent)


def dumps_json(obj: Any) -> bytes:
    """Strict JSON bytes (sorted keys, indented, trailing newline)."""
    return (json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n").encode()


def write_json(
    path: Path, obj: Any, *, readonly: bool = False, pause_point: str | None = None
) -> None:
    """Write strict JSON (sorted keys, indented) atomically."""
    atomic_write_bytes(path, dumps_json(obj), readonly=readonly, pause_point=pause_point)


def write_new_file(path: Path, data: bytes, *, readonly: bool = True) -> None:
    """Write a file that must not exist yet (inside a temp directory) and fsync it."""
    with open(path, "xb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    if readonly:
        os.chmod(path, READONLY)


def read_json(path: Path, default: Any = None) -> Any:
    """Read a JSON file; ``default`` if it does not exist.

    Raises:
        RegistryCorruptError: If the file is not valid JSON.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        return default
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RegistryCorruptError(
            f"{path}: invalid JSON ({exc.msg} at line {exc.lineno})"
        ) from None
    except RecursionError:
        raise RegistryCorruptError(f"{path}: invalid JSON (nested too deeply)") from None


def append_jsonl(path: Path, record: Any) -> None:
    """Append one JSON line and fsync (call under the lock).

    A torn last line left by a killed writer is closed with a newline first, so it stays one
    unreadable line (skipped by :func:`read_jsonl`) and never merges with the new record.
    """
    line = json.dumps(record, sort_keys=True, allow_nan=False).encode() + b"\n"
    with refused_writes(path, "the line was not added (a torn one is skipped when read)"):
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            size = os.fstat(fd).st_size
            if size and os.pread(fd, 1, size - 1) != b"\n":
                line = b"\n" + line
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)


def read_jsonl(path: Path) -> list[Any]:
    """The records of a JSON-lines file, skipping lines that do not parse (torn by a crash)."""
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        return []
    records = []
    for line in raw.splitlines():
        try:
            records.append(json.loads(line))
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
            continue
    return records


def make_temp_dir(parent: Path, label: str) -> Path:
    """A new temp directory in ``parent`` (ignored by readers until published)."""
    Path(parent).mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{label}-", dir=parent))
    os.chmod(tmp, DIR_MODE)  # mkdtemp makes 0700
    return tmp


def publish_dir(tmp: Path, dest: Path, *, pause_point: str | None = None) -> None:
    """Rename a fully written temp directory to ``dest`` (one atomic step).

    Raises:
        ImmutableVersionError: If ``dest`` exists (it is never written into or replaced).
    """
    for entry in Path(tmp).iterdir():  # make the contents durable before they become visible
        if entry.is_file():
            fd = os.open(entry, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
    fsync_dir(tmp)
    if pause_point:
        pause(pause_point)
    if dest.exists():
        raise ImmutableVersionError(f"{dest} exists: versions are immutable, not written into")
    try:
        os.rename(tmp, dest)  # fails on a non-empty existing directory: never merges
    except OSError as exc:
        raise ImmutableVersionError(
            f"{dest} exists: versions are immutable ({exc.strerror})"
        ) from None
    fsync_dir(dest.parent)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            path.unlink()


def clean_temp(parent: Path) -> int:
    """Remove leftover ``.tmp-*`` entries in ``parent`` (call under the lock); returns how many."""
    try:
        entries = [p for p in Path(parent).iterdir() if p.name.startswith(TEMP_PREFIX)]
    except FileNotFoundError:
        return 0
    for entry in entries:
        _remove(entry)
    return len(entries)


class RegistryLock:
    """Exclusive inter-process lock on ``<root>/.lock`` (``fcntl.flock``), reentrant per object.

    Args:
        root: Registry root (created if missing).
        timeout: Seconds to wait for another process before :class:`RegistryLockedError`.
    """

    def __init__(self, root: Path, timeout: float = 60.0) -> None:
        self.path = Path(root) / ".lock"
        self.timeout = float(timeout)
        self._mutex = threading.RLock()
        self._depth = 0
        self._fd: int | None = None

    def __enter__(self) -> RegistryLock:
        self._mutex.acquire()
        try:
            if self._depth == 0:
                self._fd = self._acquire()
            self._depth += 1
        except BaseException:
            self._mutex.release()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self._depth -= 1
            if self._depth == 0 and self._fd is not None:
                fcntl.flock(self._fd, fcntl.LOCK_UN)
                os.close(self._fd)
                self._fd = None
        finally:
            self._mutex.release()

    def _acquire(self) -> int:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        deadline = time.monotonic() + self.timeout
        delay = 0.001
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return fd
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    os.close(fd)
                    raise RegistryLockedError(
                        f"registry {self.path.parent} is locked by another process "
                        f"(waited {self.timeout:g} s; lock file {self.path})"
                    ) from None
                time.sleep(delay)
                delay = min(delay * 2, 0.05)
            except BaseException:
                os.close(fd)
                raise
