"""How many threads the tick kernel of a run uses: the serial path, or blocks of robots at once.

The tree of a graph-world swarm in compiled segments runs either robot after robot
(:func:`~edlc.sim.rescue.kernels._rescue_tick`, the serial path) or in blocks of
:data:`~edlc.sim.rescue.kernels.BLOCK` robots on numba's threads
(:func:`~edlc.sim.rescue.kernels.rescue_tick_blocks`). Both give the same bits, whatever the
number of threads, so the choice is not part of a run's config and not recorded.

The choice (``edlc simulate --threads``, or the ``EDLC_THREADS`` environment variable):

* ``auto`` (the default): the blocks for swarms of at least :data:`PARALLEL_MIN_ROBOTS` robots,
  on all of numba's threads (``NUMBA_NUM_THREADS``, by default the machine's cores), when that is
  more than one; the serial path for smaller swarms (a parallel launch costs more than it saves
  there);
* ``1``: the serial path;
* ``N`` (2 or more): the blocks for every swarm, on ``N`` threads (at most
  ``NUMBA_NUM_THREADS``; under ``EDLC_NO_JIT=1`` the blocks run one after the other).
"""

from __future__ import annotations

import os

from edlc._jit import JIT
from edlc.errors import EdlcError

__all__ = ["PARALLEL_MIN_ROBOTS", "ThreadsError", "parallel_tree", "parse_threads", "set_threads"]

PARALLEL_MIN_ROBOTS = 512
"""``auto`` runs the tree in parallel blocks from this many robots. Measured on 2 cores (the
kernel's seconds over 20 paper-static episodes): 0.31 s in blocks against 0.37 s serial at 500
robots, 0.21 s against 0.19 s at 250."""

_chosen: int | None = None
"""The threads set by :func:`set_threads` (``None``: ``EDLC_THREADS``, else ``auto``)."""


class ThreadsError(EdlcError):
    """A thread count that is not ``auto`` or a positive number, or more than numba has."""


def parse_threads(text: str | int | None) -> int:
    """``auto`` (or ``None``, ``""``) -> 0; a positive count as itself.

    Raises:
        ThreadsError: Anything else, or more threads than numba was started with.
    """
    if text is None or (isinstance(text, str) and text.strip().lower() in ("", "auto")):
        return 0
    try:
        n = int(text)
    except ValueError:
        raise ThreadsError(f"threads must be 'auto' or a positive number, not {text!r}") from None
    if n < 1:
        raise ThreadsError(f"threads must be 'auto' or a positive number, not {text!r}")
    most = _most_threads()
    if JIT and n > most:
        raise ThreadsError(
            f"threads {n} is more than numba's {most} (set NUMBA_NUM_THREADS={n} to allow it)"
        )
    return n


def set_threads(threads: str | int | None) -> None:
    """Choose the threads for the runs of this process (see the module).

    ``None``: the environment's ``EDLC_THREADS``, else ``auto``.
    """
    global _chosen
    _chosen = None if threads is None else parse_threads(threads)


def parallel_tree(n_robots: int) -> bool:
    """Whether a swarm of ``n_robots`` runs its tree in parallel blocks (numba's threads set).

    Raises:
        ThreadsError: ``EDLC_THREADS`` holds something :func:`parse_threads` refuses.
    """
    chosen = _chosen if _chosen is not None else parse_threads(os.environ.get("EDLC_THREADS"))
    if chosen == 0:
        chosen = _most_threads() if n_robots >= PARALLEL_MIN_ROBOTS else 1
    if chosen == 1:
        return False
    if JIT:  # (without numba the blocks run one after the other, as plain Python)
        import numba

        numba.set_num_threads(chosen)
    return True


def _most_threads() -> int:
    """The threads numba was started with (``NUMBA_NUM_THREADS``; 1 without numba)."""
    if not JIT:
        return 1
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
