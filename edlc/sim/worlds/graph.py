"""The discrete-time graph world: the true navigation graph, its targets, and its damage.

Robots live on nodes and cross one edge per tick (the ``go`` leaf of
:mod:`edlc.sim.rescue.leaves`). The
world's graph is replaced, never mutated, when damage happens, so plans and recordings that hold
the old graph stay valid.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from edlc.sim.graph import NavGraph

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.sim.scenario.model import DamageEvent
    from edlc.sim.worlds.base import TickedSwarm

__all__ = ["DamageReport", "GraphWorld"]


@dataclass(frozen=True)
class DamageReport:
    """What one damage event did to the graph."""

    kind: str
    edges_before: int
    edges_after: int
    edges_removed: int
    edges_added: int
    cost_noise: float


class GraphWorld:
    """The true world of a run: a :class:`~edlc.sim.worlds.base.Terrain` and its own ``World``.

    Args:
        graph: The initial navigation graph (home and victim sites included).
    """

    kind = "graph"

    def __init__(self, graph: NavGraph) -> None:
        self.graph = graph
        self.targets = np.concatenate([[graph.home], graph.sites]).astype(np.int32)
        self.site_mask = np.zeros(graph.n_nodes, dtype=bool)
        self.site_mask[graph.sites] = True

    # -- the per-swarm world interface (the physics world implements the same) ------------------
    def for_swarm(self, n_robots: int, seed: np.random.SeedSequence) -> GraphWorld:
        """The world one swarm lives in: the graph world has no per-swarm state, so itself."""
        return self

    def go_leaves(self) -> None:
        """Replacement ``go`` leaves (``None``: the rescue leaves' one-edge-per-tick ``go``)."""
        return None

    def after_tick(self, swarm: TickedSwarm) -> None:
        """Advance the world after the robots' XBT tick (nothing to do in discrete time)."""

    def positions(self, swarm: TickedSwarm) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(x, y, heading)`` of the robots: the coordinates of their nodes, no heading."""
        return self.positions_at(swarm.arrays.node)

    def positions_at(self, node: np.ndarray) -> tuple[np.ndarray, np.ndarray, None]:
        """``(x, y, heading)`` of robots at these nodes (the coordinates of the nodes)."""
        xy = self.graph.coords[node]
        return xy[..., 0], xy[..., 1], None

    def graph_changed(self) -> None:
        """Called after damage replaced :attr:`graph` (nothing cached here)."""

    def apply_damage(self, event: DamageEvent, rng: np.random.Generator, kind: str) -> DamageReport:
        """Replace the graph by a damaged copy; report the edge changes."""
        old = self.graph
        new = event.apply(old, rng)
        old_keys, new_keys = old.keys, new.keys
        removed = int(np.setdiff1d(old_keys, new_keys, assume_unique=True).size)
        added = int(np.setdiff1d(new_keys, old_keys, assume_unique=True).size)
        self.graph = new
        return DamageReport(kind, old.n_edges, new.n_edges, removed, added, event.cost_noise)
