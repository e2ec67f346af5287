"""What the rescue leaves need of the teachers at home: the :class:`Home` protocol.

The rescue leaves meet the teachers only through this protocol (dependency inversion: the
simulation defines what it needs, :class:`edlc.teachers.school.School` implements it), so ``sim``
imports nothing of ``teachers``. A robot's plan is a slot number in the home's plan book
(``arrays.plan``); the leaves ask the home what a slot says.

Each lookup exists over index arrays (the batched leaves) and for one robot (the ``*_one`` forms,
plain Python, for the reference leaves). ``visit`` and ``delivered`` take an index array in both
forms: what happens at home is the school's logic, in one place.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:  # pragma: no cover - typing only
    import numpy as np

    from edlc.sim.graph import NavGraph
    from edlc.sim.rescue.arrays import SwarmArrays
    from edlc.sim.rescue.samples import Samples

__all__ = ["Home"]


class Home(Protocol):
    """The teachers at home of one swarm, as the rescue leaves see them."""

    def begin_tick(self, tick: int) -> None:
        """Start a tick (the swarm calls it first, before any leaf)."""
        ...

    def epsilon_of(self, teacher: np.ndarray) -> np.ndarray:
        """The current exploration rate of each teacher index (-1: no teacher, rate 0)."""
        ...

    def epsilon_one(self, teacher: int) -> float:
        """:meth:`epsilon_of` for one teacher index."""
        ...

    def epsilons(self) -> np.ndarray:
        """Every teacher's current exploration rate, then 0 (index -1: no teacher)."""
        ...

    def plan_tables(self) -> np.ndarray:
        """``(P, K, n)`` the next-hop tables of every plan slot (what :meth:`next_hop` reads)."""
        ...

    def plan_costs(self) -> np.ndarray:
        """``(P, K, n)`` the plans' costs to each target of every slot (``inf`` where unknown)."""
        ...

    def next_hop(self, plan: np.ndarray, target: np.ndarray, node: np.ndarray) -> np.ndarray:
        """Next hop of each plan slot toward the target (-1 without plan or target)."""
        ...

    def next_hop_one(self, plan: int, target: int, node: int) -> int:
        """:meth:`next_hop` for one robot."""
        ...

    def cost_to_target(self, plan: np.ndarray, target: np.ndarray, node: np.ndarray) -> np.ndarray:
        """The plans' cost from ``node`` to the target (``inf`` without plan, target or path)."""
        ...

    def cost_to_target_one(self, plan: int, target: int, node: int) -> float:
        """:meth:`cost_to_target` for one robot."""
        ...

    def visit(
        self,
        robots: np.ndarray,
        samples: Samples,
        owner: np.ndarray,
        arrays: SwarmArrays,
        graph: NavGraph,
    ) -> None:
        """Robots at home hand in their samples and take plans (written into ``arrays``).

        Args:
            robots: Index array of the visiting robots.
            samples: Their samples since the last visit (robot by robot, in time order).
            owner: The teacher whose decision each sample followed.
            arrays: The swarm's arrays (``plan`` and ``teacher`` are updated).
            graph: The true graph (a noisy channel repairs plans against it).
        """
        ...

    def delivered(self, robots: np.ndarray, arrays: SwarmArrays) -> None:
        """Robots delivered a victim: judge the teachers they followed, reset their tallies."""
        ...
