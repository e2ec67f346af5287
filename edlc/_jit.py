"""The one place numba is imported: :func:`njit` for edlc's compiled kernels.

Kernels are compiled with numba's defaults that keep results bit-exact on every CPU (design §10,
``docs/xbt-semantics.md``): no ``fastmath`` (so no reassociation and no FMA contraction), no
``parallel`` unless asked (below), no math library calls (the kernels use only ``+ - *``,
comparisons and truncation, which IEEE 754 fixes to the bit). ``@njit(inline="always")`` marks a
helper that numba pastes into the kernels calling it.

``@njit(parallel=True)`` is for a kernel whose only parallel loop is a :data:`prange` over blocks
of robots fixed by the kernel (never by the thread count), where each block writes only its own
slots and anything shared is combined afterwards in block order: no reduction, no order that
depends on the threads, so the results are the same bits for any ``NUMBA_NUM_THREADS``
(``tests/test_threads.py``).

Compiled code is cached on disk, in a folder that cannot go stale. numba's own ``cache=True``
keys a kernel on its own source file only, but a kernel also bakes in what it reads from other
files at compile time (``edlc.codes``, ``arrays.RECENT``, the ``portable_math`` constants, the
helpers it calls), so a change there would be served the old compiled code. Here each kernel is
cached in ``<numba's folder>/jit-<digest>/``, where the digest is a sha256 over every ``.py``
file of the package the kernel's module belongs to (and of edlc, when that is another package),
edlc's version and numba's version: any change to a source file picks a new folder, hence a
fresh compile. The digest is computed once per process and package (about 170 files of edlc, a
few milliseconds). numba's folder is chosen as numba chooses it: under ``NUMBA_CACHE_DIR`` when
that is set, else the module's ``__pycache__`` when it is writable, else numba's user-wide cache
directory. Folders of other digests beside the one in use are removed when they have not been
written for ten minutes (a process still using one re-creates it if it must save). Without a
writable place, kernels are compiled in every process. ``NUMBA_CACHE_LOCATOR_CLASSES``, when set,
replaces all of this with the classes it names.

``EDLC_NO_JIT=1`` returns the kernels as plain Python: the same code, slow, for debugging, coverage
and machines without numba (:data:`JIT` tells which one is in use).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import pickle
import re
import shutil
import sys
import time
from collections.abc import Callable
from typing import Any, Literal, TypeVar, overload

from edlc._version import version

__all__ = [
    "JIT",
    "JIT_UNAVAILABLE",
    "announce_compile",
    "njit",
    "prange",
    "set_compile_notice",
]

F = TypeVar("F", bound=Callable[..., Any])
Inline = Literal["never", "always"]

JIT_UNAVAILABLE: str | None = None
"""Why the kernels run as plain Python (``None``: they are compiled)."""

if os.environ.get("EDLC_NO_JIT", "") not in ("", "0"):
    JIT_UNAVAILABLE = "EDLC_NO_JIT is set"
else:
    try:
        import numba
        from numba.core.caching import (
            CompileResultCacheImpl,
            FunctionCache,
            IndexDataCacheFile,
            _CacheLocator,
        )
    except ImportError as exc:  # pragma: no cover - numba is a dependency
        JIT_UNAVAILABLE = f"numba is not importable ({exc})"

JIT = JIT_UNAVAILABLE is None
"""Whether :func:`njit` compiles (False under ``EDLC_NO_JIT=1``)."""

prange: Any = numba.prange if JIT else range
"""numba's parallel ``range`` in a ``parallel=True`` kernel (plain ``range`` without numba)."""

_EDLC_ROOT = os.path.dirname(os.path.abspath(__file__))
_FOLDER = re.compile(r"jit-[0-9a-f]{16}")
_PRUNE_AFTER_S = 600.0
"""Folders of other digests are removed when not written for this long."""


@overload
def njit(
    fn: F, *, inline: Inline = "never", refcounts: bool = True, parallel: bool = False
) -> F: ...
@overload
def njit(
    fn: None = None, *, inline: Inline = "never", refcounts: bool = True, parallel: bool = False
) -> Callable[[F], F]: ...
def njit(
    fn: F | None = None,
    *,
    inline: Inline = "never",
    refcounts: bool = True,
    parallel: bool = False,
) -> F | Callable[[F], F]:
    """Compile ``fn`` with numba (``nopython``, cached, no fastmath), or return it as it is.

    Used bare (``@njit``) or with options:

    * ``inline="always"``: numba pastes the function into its callers (a rule written once for
      several kernels, at no call cost);
    * ``refcounts=False``: compiled without numba's reference counting (its ``_nrt`` option). For
      kernels that only read and write the arrays they are given and allocate none: there every
      read of an array from a struct (``robots.node``) and every array passed to an inlined helper
      is otherwise an atomic increment and decrement, which in the loops over robots and
      candidates cost 3x the work (measured on the graph kernel: 11.4 us a tick against 3.8).
      A kernel that allocates fails to compile with it (a typing error, never a silent one).
    * ``parallel=True``: its :data:`prange` loops run on numba's threads (see the module for the
      rule that keeps their results independent of the thread count).

    The disk cache is keyed by the package's source files (see the module).
    """
    if fn is None:
        return functools.partial(njit, inline=inline, refcounts=refcounts, parallel=parallel)
    if not JIT:
        return fn
    options: dict[str, Any] = {"inline": inline, "_nrt": refcounts}  # (_nrt: not in the stubs)
    kernel: Any = numba.njit(fastmath=False, parallel=parallel, nogil=True, **options)(fn)
    with contextlib.suppress(RuntimeError):  # no writable place: compiled in every process
        kernel._cache = _KeyedCache(fn)
    return kernel


def _tree_digest(path: str) -> bytes:
    """sha256 over the ``.py`` files under ``path`` (a folder) or of ``path`` (a file)."""
    h = hashlib.sha256()
    if os.path.isfile(path):
        files = [(os.path.basename(path), path)]
    else:
        files = []
        for folder, subfolders, names in os.walk(path):
            subfolders[:] = sorted(d for d in subfolders if d != "__pycache__")
            files += [
                (os.path.relpath(os.path.join(folder, n), path), os.path.join(folder, n))
                for n in sorted(names)
                if n.endswith(".py")
            ]
    for rel, full in files:
        with open(full, "rb") as f:
            data = f.read()
        h.update(b"%s\0%d\0" % (rel.encode("utf-8", "surrogateescape"), len(data)))
        h.update(data)
    return h.digest()


@functools.cache
def _package_digest(roots: tuple[str, ...]) -> str:
    """The digest naming the cache folder of kernels whose package lives in ``roots``."""
    h = hashlib.sha256(f"edlc-jit 1\0{version()}\0{numba.__version__}\0".encode())
    for root in (*roots, *(() if _EDLC_ROOT in roots else (_EDLC_ROOT,))):
        h.update(_tree_digest(root))
    return h.hexdigest()


def _roots_of(py_func: Callable[..., Any]) -> tuple[str, ...] | None:
    """The folders (or the file) of the top-level package of ``py_func``'s module."""
    top = sys.modules.get(getattr(py_func, "__module__", None) or "", None)
    if top is None:
        return None
    top = sys.modules.get(top.__name__.partition(".")[0], top)
    paths = getattr(top, "__path__", None)
    if paths is not None:
        return tuple(sorted(os.path.abspath(p) for p in paths))
    file = getattr(top, "__file__", None)
    return (os.path.abspath(file),) if file else None


_pruned: set[str] = set()


def _prune(base: str, keep: str) -> None:
    """Remove the folders of other digests in ``base`` not written for a while (once a process)."""
    if base in _pruned:
        return
    _pruned.add(base)
    try:
        entries = list(os.scandir(base))
    except OSError:
        return
    now = time.time()
    for entry in entries:
        try:
            if (
                entry.name != keep
                and _FOLDER.fullmatch(entry.name)
                and entry.is_dir(follow_symlinks=False)
                and now - entry.stat(follow_symlinks=False).st_mtime > _PRUNE_AFTER_S
            ):
                shutil.rmtree(entry.path, ignore_errors=True)
        except OSError:
            pass


if JIT:

    class _KeyedLocator(_CacheLocator):
        """numba's own choice of folder for a function, one level down: ``jit-<digest>/``."""

        def __init__(self, inner: Any, digest: str) -> None:
            self._inner = inner
            self._digest = digest
            self._folder = f"jit-{digest[:16]}"
            self._base = inner.get_cache_path()
            self._cache_path = os.path.join(self._base, self._folder)

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_source_stamp(self) -> Any:
            return (self._digest, self._inner.get_source_stamp())

        def get_disambiguator(self) -> str:
            return str(self._inner.get_disambiguator())

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> _KeyedLocator | None:
            roots = _roots_of(py_func)
            if roots is None:
                return None
            digest = _package_digest(roots)
            inner_cls: Any
            for inner_cls in CompileResultCacheImpl._locator_classes:
                inner = inner_cls.from_function(py_func, py_file)
                if inner is None:
                    continue
                self = cls(inner, digest)
                try:
                    self.ensure_cache_path()
                except OSError:
                    continue
                _prune(self._base, self._folder)
                return self
            return None

    class _KeyedImpl(CompileResultCacheImpl):
        _locator_classes = [_KeyedLocator]  # noqa: RUF012 - numba's own layout

    class _SignatureNamedFile(IndexDataCacheFile):
        """numba's index and data files of a function, each data file named by its signature.

        numba numbers a function's data files in the order it meets their signatures (``.1.nbc``,
        ``.2.nbc``). Two processes that compile two signatures of one function at once (the
        test suite's workers) can then both write ``.1.nbc``, and the index of one points at the
        other's code: a later process loads code of the wrong types and crashes (seen with the
        robots' loop, called with ``Literal[int](0)`` and with ``int64`` bounds). Named by a
        digest of the signature, two signatures never share a file; a lost index entry only
        means one more compile.
        """

        def save(self, key: Any, data: Any) -> None:
            overloads = self._load_index()
            digest = hashlib.sha256(pickle.dumps(key)).hexdigest()[:16]
            name = f"{self._index_name.removesuffix('.nbi')}.{digest}.nbc"
            if overloads.get(key) != name:
                overloads[key] = name
                self._save_index(overloads)
            self._save_data(name, data)

    class _KeyedCache(FunctionCache):
        """numba's per-function cache, in the folder of :class:`_KeyedLocator`."""

        _impl_class = _KeyedImpl

        def __init__(self, py_func: Any) -> None:
            super().__init__(py_func)
            self._cache_file.__class__ = _SignatureNamedFile


_notice: Callable[[str], None] | None = None


def set_compile_notice(notice: Callable[[str], None] | None) -> None:
    """Where :func:`announce_compile` says that kernels are being compiled (``None``: nowhere)."""
    global _notice
    _notice = notice


def _on_disk(kernel: Any) -> bool:
    """Whether numba's cache holds compiled code of ``kernel`` (best effort: numba internals)."""
    try:
        return bool(os.path.exists(kernel._cache._cache_file._index_path))
    except AttributeError:  # pragma: no cover - another numba layout: assume it is cached
        return True


def announce_compile(kernel: Any, what: str) -> None:
    """Before the first call of ``kernel`` in this process: say so if it must be compiled.

    Nothing is said when the kernels run as Python, are compiled already, or are in the cache.
    """
    if not JIT or _notice is None or kernel.signatures or _on_disk(kernel):
        return
    _notice(f"compiling {what} (the first run only; cached for later runs)")
