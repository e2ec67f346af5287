"""edlc: run, record, replay and improve experiments with adaptive robot swarms.

The package follows the Ensemble Development Life Cycle: robots run Extended Behaviour Trees
(:mod:`edlc.xbt`) in simulated worlds (:mod:`edlc.sim`), learn from teachers
(:mod:`edlc.teachers`), every run is recorded to MCAP (:mod:`edlc.record`), analysed and used
for retraining (:mod:`edlc.feedback`) and redeployed through a versioned registry
(:mod:`edlc.lifecycle`).
"""

from __future__ import annotations

import functools

__all__ = ["__version__"]


@functools.cache
def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("edlc")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
        return "0.0.0+unknown"


def __getattr__(name: str) -> str:
    """``edlc.__version__``, read from the installed metadata when first asked for.

    ``importlib.metadata`` costs 45-60 ms at start-up (it parses the package's metadata), which
    ``edlc --help`` does not need.
    """
    if name == "__version__":
        return _version()
    raise AttributeError(f"module 'edlc' has no attribute {name!r}")
