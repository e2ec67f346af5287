"""The seed tree of a run: every random draw of a run comes from one named branch of it.

Two roots, so that the world can be shared by runs that differ in everything else
(``Scenario.world_seed``):

``SeedSequence(scenario.world_seed_value).spawn(8)``
    child 0 the world graph, child 1 the teachers' imperfect maps, child 2 the damage events
    (children 3-7 unused).
``SeedSequence(scenario.seed).spawn(8)``
    child 3 the robots' per-tick draws, child 4 the schools' acceptance draws, child 5 the XBT
    engines (q_choice exploration), child 6 the per-swarm worlds (physics bodies); each spawns
    one child per swarm (children 0-2 and 7 unused: the world moved to its own root).

The child numbers are part of the recording format in effect: changing one changes every fixture.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ["RunSeeds", "SeedSource", "SwarmSeeds"]

_WORLD_GRAPH, _TEACHER_MAP, _DAMAGE = 0, 1, 2
_ROBOTS, _SCHOOLS, _XBT, _BODIES = 3, 4, 5, 6
_CHILDREN = 8


class SeedSource(Protocol):
    """What the tree needs of a :class:`~edlc.sim.scenario.Scenario`."""

    @property
    def seed(self) -> int:
        """The run's seed."""
        ...

    @property
    def world_seed_value(self) -> int:
        """The world's seed."""
        ...


@dataclass(frozen=True)
class SwarmSeeds:
    """The seeds of one swarm.

    Attributes:
        robots: The robots' per-tick draws (``TickRandom``).
        school: The school's acceptance draws.
        xbt: The XBT engine (q_choice exploration).
        body: The swarm's world (e.g. the physics bodies).
    """

    robots: np.random.SeedSequence
    school: np.random.SeedSequence
    xbt: np.random.SeedSequence
    body: np.random.SeedSequence


@dataclass(frozen=True)
class RunSeeds:
    """The whole seed tree of a run (see the module docstring for its layout).

    Attributes:
        world_graph: Generating the world graph.
        teacher_map: Corrupting the teachers' copy of the map.
        damage: The damage events.
        swarms: One :class:`SwarmSeeds` per swarm.
    """

    world_graph: np.random.SeedSequence
    teacher_map: np.random.SeedSequence
    damage: np.random.SeedSequence
    swarms: tuple[SwarmSeeds, ...]

    @classmethod
    def derive(cls, seed: int, world_seed: int, swarms: int = 0) -> RunSeeds:
        """The seed tree of a run.

        Args:
            seed: The run's seed (``Scenario.seed``).
            world_seed: The world's seed (``Scenario.world_seed_value``).
            swarms: Number of swarms (``0`` for the world's seeds only).
        """
        world = np.random.SeedSequence(world_seed).spawn(_CHILDREN)
        run = np.random.SeedSequence(seed).spawn(_CHILDREN)
        per = [run[i].spawn(swarms) for i in (_ROBOTS, _SCHOOLS, _XBT, _BODIES)]
        return cls(
            world_graph=world[_WORLD_GRAPH],
            teacher_map=world[_TEACHER_MAP],
            damage=world[_DAMAGE],
            swarms=tuple(SwarmSeeds(*parts) for parts in zip(*per, strict=True)),
        )

    @classmethod
    def of(cls, scenario: SeedSource, swarms: int = 0) -> RunSeeds:
        """The seed tree of a run of ``scenario`` with ``swarms`` swarms."""
        return cls.derive(scenario.seed, scenario.world_seed_value, swarms)
