"""Viewing and comparing recorded runs: playback, diff, Rerun export.

Replay sits on top of :mod:`edlc.record` (the file format) and reads runs only through it; the
recording side never imports this package.

* :mod:`~edlc.replay.playback`: message selection by tick, episode and topic, per-tick views and
  the ``edlc replay --json`` stream.
* :mod:`~edlc.replay.diff`: two recordings compared topic by topic (``edlc diff``).
* :mod:`~edlc.replay.message_json`: decoded messages as JSON-ready dicts.
* :mod:`~edlc.replay.rerun`: export to a Rerun recording or a live viewer (``edlc replay --rerun``).

Re-simulating a recording and comparing it (``edlc replay --verify``) is
:mod:`edlc.experiment.verify`: it needs the simulation, which sits above the format.
"""
