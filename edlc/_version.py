"""The installed edlc version, read from the package metadata when first asked for.

A module of its own (importing nothing of ours), so that a module below the face, such as
:mod:`edlc._jit`, can ask for the version without importing ``edlc`` itself, whose lazy names
reach every part of the package (``tests/test_architecture.py``, ``lint-imports``).
"""

from __future__ import annotations

import functools

__all__ = ["version"]


@functools.cache
def version() -> str:
    """``edlc``'s version (``0.0.0+unknown`` in a source tree that is not installed).

    ``importlib.metadata`` costs 45-60 ms (it parses the package's metadata): only when asked.
    """
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed

    try:
        return installed("edlc")
    except PackageNotFoundError:  # pragma: no cover - a source tree without install
        return "0.0.0+unknown"
