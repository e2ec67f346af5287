"""Running experiments: world x swarms x teachers -> recorder.

:func:`run` plays a :class:`RunConfig` episode by episode and tick by tick and records everything
to MCAP; the same config gives the same file, byte for byte.

* :mod:`~edlc.experiment.config`: :class:`RunConfig`, :class:`RunResult`, the bundled designs.
* :mod:`~edlc.experiment.seeds`: :class:`~edlc.experiment.seeds.RunSeeds`, the seed tree.
* :mod:`~edlc.experiment.parts`: building a run's world, teachers and swarms.
* :mod:`~edlc.experiment.loop`: the tick loop (stepping only: ``_step``).
* :mod:`~edlc.experiment.recording`: every recorder call of a run.
* :mod:`~edlc.experiment.run`: :func:`run`.
* :mod:`~edlc.experiment.verify`: re-simulating a recording and comparing it message by message.
"""

from edlc.experiment.config import EpisodeResult, RunConfig, RunInterrupted, RunResult
from edlc.experiment.run import run

__all__ = ["EpisodeResult", "RunConfig", "RunInterrupted", "RunResult", "run"]
