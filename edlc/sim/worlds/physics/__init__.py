"""The pymunk physics world: the same controllers drive robots as 2D bodies along the graph.

Select it with ``world = "physics"`` in a scenario (``edlc simulate --world physics``); its settings
are the scenario's ``[physics]`` table (:class:`PhysicsParams`). See ``docs/physics.md``.

* :mod:`~edlc.sim.worlds.physics.params`: the settings, validated.
* :mod:`~edlc.sim.worlds.physics.space`: the pymunk space and the bulk (``pymunk.batch``)
  transfers.
* :mod:`~edlc.sim.worlds.physics.world`: :class:`PhysicsTerrain` (per run),
  :class:`PhysicsWorld` (per swarm): the ``go`` leaf, steering and arrival.
"""

from edlc.sim.worlds.physics.params import PhysicsParams
from edlc.sim.worlds.physics.world import PhysicsTerrain, PhysicsWorld

__all__ = ["PhysicsParams", "PhysicsTerrain", "PhysicsWorld"]
