"""The worlds robots live in, and the leaf registry of a world by name.

* :mod:`~edlc.sim.worlds.base`: the :class:`World` / :class:`Terrain` protocols (what the run loop
  and the leaves use).
* :mod:`~edlc.sim.worlds.graph`: :class:`GraphWorld`, discrete time, one edge per tick.
* :mod:`~edlc.sim.worlds.physics`: the pymunk world (imported on demand: it needs pymunk).

:func:`world_registry` gives the leaves a tree may name in a world (``edlc xbt check --world
graph``): the tree engine knows no world, so the CLI composes :func:`edlc.xbt.check.check` with it.
"""

from __future__ import annotations

from collections.abc import Callable

from edlc.errors import EdlcError
from edlc.sim.rescue.registry import leaf_registry
from edlc.sim.worlds.base import GoLeaves, Terrain, TickedSwarm, World
from edlc.sim.worlds.graph import DamageReport, GraphWorld
from edlc.xbt.leaves import LeafRegistry

__all__ = [
    "WORLDS",
    "DamageReport",
    "GoLeaves",
    "GraphWorld",
    "Terrain",
    "TickedSwarm",
    "UnknownWorldError",
    "World",
    "world_registry",
]

WORLDS: dict[str, Callable[[], LeafRegistry]] = {"graph": leaf_registry}
"""World names accepted by :func:`world_registry` -> the function building its leaf registry."""


class UnknownWorldError(EdlcError):
    """No world of that name (see :data:`WORLDS`)."""


def world_registry(name: str) -> LeafRegistry:
    """The leaf registry of a world, by name (``"graph"``: the rescue leaves).

    Args:
        name: A key of :data:`WORLDS`.

    Returns:
        The world's leaves, with their batched and reference forms.

    Raises:
        UnknownWorldError: Unknown world name.
    """
    try:
        build = WORLDS[name]
    except KeyError:
        known = ", ".join(sorted(WORLDS))
        raise UnknownWorldError(f"unknown world {name!r} (known: {known})") from None
    return build()
