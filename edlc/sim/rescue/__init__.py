"""The rescue task: robots that find victims and carry them home, taught by teachers at home.

* :mod:`~edlc.sim.rescue.arrays`: the robots' state as arrays, per-tick draws, sample and event
  buffers.
* :mod:`~edlc.sim.rescue.samples`: :class:`Samples`, the move samples students hand in.
* :mod:`~edlc.sim.rescue.home`: :class:`Home`, what the leaves need of the teachers at home.
* :mod:`~edlc.sim.rescue.leaves`: :class:`RescueSwarm`, the batched leaves (the fast path).
* :mod:`~edlc.sim.rescue.reference`: the same leaves for one robot in plain Python (the
  specification).
* :mod:`~edlc.sim.rescue.kernels` and :mod:`~edlc.sim.rescue.compiled`: the compiled engine (the
  rescue tree as one numba kernel) and :func:`~edlc.sim.rescue.compiled.rescue_engine`, which
  picks a swarm's engine.
* :mod:`~edlc.sim.rescue.registry`: :func:`leaf_registry`, both forms under the leaf names of the
  rescue XBTs (``edlc/data/xbt/``).
"""

from edlc.sim.rescue.arrays import GROUPS, RECENT, SampleBuffer, SwarmArrays, TickEvents, TickRandom
from edlc.sim.rescue.home import Home
from edlc.sim.rescue.leaves import RescueSwarm
from edlc.sim.rescue.reference import RobotView
from edlc.sim.rescue.registry import leaf_registry
from edlc.sim.rescue.samples import Samples, SamplesError

__all__ = [
    "GROUPS",
    "RECENT",
    "Home",
    "RescueSwarm",
    "RobotView",
    "SampleBuffer",
    "Samples",
    "SamplesError",
    "SwarmArrays",
    "TickEvents",
    "TickRandom",
    "leaf_registry",
]
