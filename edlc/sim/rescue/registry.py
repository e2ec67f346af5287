"""The rescue leaves of a world, both forms: :func:`leaf_registry`.

The batched forms are the methods of :class:`~edlc.sim.rescue.leaves.RescueSwarm`, the reference
forms the functions of :mod:`~edlc.sim.rescue.reference`; each name is registered with both (and
the batched method's docstring). A world whose moves are not one edge per tick (the physics world)
brings its own ``go``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

from edlc.sim.rescue.leaves import RescueSwarm, shaped_go
from edlc.sim.rescue.reference import REFERENCE_LEAVES
from edlc.xbt.leaves import LeafKind, LeafRegistry

if TYPE_CHECKING:  # pragma: no cover - typing only
    from collections.abc import Callable

    import numpy as np

    from edlc.sim.worlds.base import GoLeaves

__all__ = ["leaf_registry"]

_CURRENT_NODE_DOC = "The robot's current node (Q-table key of the q_choice move)."


def _batched(method: str) -> Callable[..., Any]:
    """The batched form of a leaf: the swarm's method of that name."""

    def leaf(ctx: RescueSwarm, agents: np.ndarray, *args: Any) -> Any:
        return getattr(ctx, method)(agents, *args)

    leaf.__name__ = method
    leaf.__doc__ = getattr(RescueSwarm, method).__doc__
    return leaf


def _current_node(ctx: RescueSwarm, agents: np.ndarray) -> np.ndarray:
    return ctx.arrays.node[agents].astype(np.int64)


def leaf_registry(go: GoLeaves | None = None) -> LeafRegistry:
    """The rescue leaves (batched and reference forms) for the bundled rescue XBTs.

    Args:
        go: Optional ``(batched, reference)`` replacement of the ``go`` action (the physics
            world's :meth:`~edlc.sim.worlds.physics.PhysicsWorld.go_leaves`). Its ``go_learn``
            is then the batched shaping of that ``go`` only (no reference form).
    """
    reg = LeafRegistry()
    for (kind_name, name), ref in REFERENCE_LEAVES.items():
        kind = cast(LeafKind, kind_name)
        if go is not None and name in ("go", "go_learn"):
            continue
        if name == "current_node":
            reg.add(kind, name, ref, batched=_current_node, doc=_CURRENT_NODE_DOC)
        else:
            reg.add(
                kind,
                name,
                ref,
                batched=_batched(name),
                doc=getattr(RescueSwarm, name).__doc__ or "",
            )
    if go is not None:
        go_batched, go_reference = go
        reg.add("action", "go", go_reference, batched=go_batched)

        def go_learn(ctx: RescueSwarm, agents: np.ndarray, dst: np.ndarray) -> Any:
            return shaped_go(ctx, agents, dst, go_batched)

        reg.add("action", "go_learn", batched=go_learn, doc=RescueSwarm.go_learn.__doc__ or "")
    return reg
