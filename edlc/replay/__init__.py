"""Viewing and comparing recorded runs: playback, diff, Rerun export.

Replay sits on top of :mod:`edlc.record` (the file format) and reads runs only through it; the
recording side never imports this package.

* :mod:`~edlc.replay.playback`: message selection by tick, episode and topic, per-tick views and
  the ``edlc replay --json`` stream.
* :mod:`~edlc.replay.diff`: two recordings compared topic by topic (``edlc diff``).
* :mod:`~edlc.replay.message_json`: decoded messages as JSON-ready dicts.
* :mod:`~edlc.replay.rerun`: export to a Rerun recording or a live viewer (``edlc replay --rerun``).

Re-simulating a recording and comparing it (``edlc replay --verify``) is
:mod:`edlc.experiment.verify`, and forking one (``edlc replay --fork-at``) is
:mod:`edlc.experiment.fork`: they need the simulation. ``edlc.replay.fork`` and
``edlc.replay.ForkChanges`` are that module's, imported on first use.
"""

from typing import Any

__all__ = ["ForkChanges", "fork"]


def __getattr__(name: str) -> Any:
    if name in __all__:  # lazily: the simulation (numba, teachers) only when forking
        from edlc.experiment import fork as fork_module

        return getattr(fork_module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
