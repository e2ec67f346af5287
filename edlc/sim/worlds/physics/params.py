"""The ``[physics]`` table of a scenario: :class:`PhysicsParams` (defined with the scenario model).

The settings are checked when a scenario is loaded, with the rest of it
(:mod:`edlc.sim.scenario.physics`); this module keeps the name the physics world has always used.
"""

from __future__ import annotations

from edlc.sim.scenario.physics import PhysicsParams

__all__ = ["PhysicsParams"]
