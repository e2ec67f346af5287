"""The one place numba is imported: :func:`njit` for edlc's compiled kernels.

Kernels are compiled with numba's defaults that keep results bit-exact on every CPU (design §10,
``docs/xbt-semantics.md``): no ``fastmath`` (so no reassociation and no FMA contraction), no
``parallel`` (no reductions whose order depends on threads), no math library calls (the kernels
use only ``+ - *``, comparisons and truncation, which IEEE 754 fixes to the bit). Compiled code is
cached (``cache=True``): in the package's ``__pycache__`` when it is writable, else in numba's
user-wide cache directory; ``NUMBA_CACHE_DIR`` chooses another place (e.g. for a read-only install).

``EDLC_NO_JIT=1`` returns the kernels as plain Python: the same code, slow, for debugging, coverage
and machines without numba (:data:`JIT` tells which one is in use).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["JIT", "JIT_UNAVAILABLE", "announce_compile", "njit", "set_compile_notice"]

F = TypeVar("F", bound=Callable[..., Any])

JIT_UNAVAILABLE: str | None = None
"""Why the kernels run as plain Python (``None``: they are compiled)."""

if os.environ.get("EDLC_NO_JIT", "") not in ("", "0"):
    JIT_UNAVAILABLE = "EDLC_NO_JIT is set"
else:
    try:
        import numba
    except ImportError as exc:  # pragma: no cover - numba is a dependency
        JIT_UNAVAILABLE = f"numba is not importable ({exc})"

JIT = JIT_UNAVAILABLE is None
"""Whether :func:`njit` compiles (False under ``EDLC_NO_JIT=1``)."""


def njit(fn: F) -> F:
    """Compile ``fn`` with numba (``nopython``, cached, no fastmath), or return it as it is."""
    if not JIT:
        return fn
    return numba.njit(cache=True, fastmath=False, parallel=False, nogil=True)(fn)  # type: ignore[return-value]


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
