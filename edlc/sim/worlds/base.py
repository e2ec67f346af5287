"""What the run loop and the rescue leaves use of a world: the World and Terrain protocols.

A run has one *terrain* (the true graph, which damage replaces; :class:`Terrain`) and one
*world* per swarm (:class:`World`), made by :meth:`Terrain.for_swarm`. The discrete
:class:`~edlc.sim.worlds.graph.GraphWorld` is both (it has no per-swarm state); the physics world
splits them (:class:`~edlc.sim.worlds.physics.PhysicsTerrain` per run,
:class:`~edlc.sim.worlds.physics.PhysicsWorld` per swarm, with its bodies). Damage is applied to
the run's graph world (:meth:`GraphWorld.apply_damage`), then every swarm's world hears of it
through :meth:`World.graph_changed`.

The protocols are structural (``typing.Protocol``): a new world implements the methods, it does
not inherit from anything here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:  # pragma: no cover - typing only
    import numpy as np

    from edlc.sim.graph import NavGraph

__all__ = ["GoLeaves", "Terrain", "TickedSwarm", "World"]

GoLeaves = tuple[Callable[..., Any], Callable[..., Any]]
"""``(batched, reference)`` forms of a world's own ``go`` action (see :meth:`World.go_leaves`)."""


class _NodeArrays(Protocol):
    @property
    def node(self) -> np.ndarray:
        """Current graph node of each robot."""
        ...


class TickedSwarm(Protocol):
    """What a world reads of the swarm that lives in it (the rescue swarm satisfies it)."""

    @property
    def tick(self) -> int:
        """The global tick being run."""
        ...

    @property
    def arrays(self) -> _NodeArrays:
        """The robots' arrays (a world reads ``node``)."""
        ...


class World(Protocol):
    """The world one swarm lives in, as the run loop and the rescue leaves see it.

    Attributes:
        kind: ``"graph"`` or ``"physics"`` (the scenario's ``world``).
        graph: The true navigation graph (replaced, never mutated, by damage).
        targets: int32 node of each target: home first, then the victim sites.
        site_mask: bool per node, True at the victim sites.
    """

    kind: str

    @property
    def graph(self) -> NavGraph:
        """The true navigation graph."""
        ...

    @property
    def targets(self) -> np.ndarray:
        """Home first, then the victim sites."""
        ...

    @property
    def site_mask(self) -> np.ndarray:
        """Whether each node is a victim site."""
        ...

    def go_leaves(self) -> GoLeaves | None:
        """The world's own ``go`` action, or ``None`` for the one-edge-per-tick graph ``go``."""
        ...

    def after_tick(self, swarm: TickedSwarm) -> None:
        """Advance the world after the robots' XBT tick (physics: drive the bodies)."""
        ...

    def positions(self, swarm: TickedSwarm) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(x, y, heading)`` of the robots (``heading`` ``None`` where the world has none)."""
        ...

    def graph_changed(self) -> None:
        """Damage replaced :attr:`graph`: drop whatever was derived from the old one."""
        ...


class Terrain(Protocol):
    """The world of a run, shared by its swarms: makes each swarm's :class:`World`."""

    kind: str

    def for_swarm(self, n_robots: int, seed: np.random.SeedSequence) -> World:
        """The world one swarm of ``n_robots`` lives in (all robots at home).

        Args:
            n_robots: Swarm size.
            seed: The swarm's own seed (for worlds with randomness of their own).
        """
        ...
