"""The reference closures of the leaves: action and condition (a template leaf also takes an arg).

An action's return value is normalised by :func:`~edlc.xbt.reference.base.as_result`; the two
common forms (a ``float`` reward, a well-formed :class:`~edlc.xbt.nodes.Result`) take a fast path.
"""

from __future__ import annotations

from typing import Any

from edlc.xbt.nodes import Result, Status
from edlc.xbt.reference.base import (
    FAILED,
    LEAF_STATUS,
    SUCCEEDED,
    AgentMemory,
    Builder,
    Run,
    as_result,
)

__all__ = ["action", "condition"]


def action(b: Builder, i: int, virtual: bool) -> Run:
    """An action leaf: ``fn(state)`` (``fn(state, arg)`` as a template) -> reward/Status/Result."""
    fn, node_id = b.leaves[i]["leaf"].fn, b.tree.ids[i]
    assert fn is not None  # resolve_leaves(need_reference=True)
    # fast paths (a float reward, a well-formed Result) inline; the rest via as_result
    status_of = LEAF_STATUS
    if i in b.tree.templates:

        def action_arg(state: Any, m: AgentMemory, arg: Any) -> tuple[Status, float]:
            value = fn(state, arg)
            kind = type(value)
            if kind is float:
                return SUCCEEDED, value
            if kind is Result and status_of.get(value[0]) is value[0] and type(value[1]) is float:
                return value  # type: ignore[no-any-return]
            return as_result(value, node_id)

        return action_arg

    def action(state: Any, m: AgentMemory) -> tuple[Status, float]:
        value = fn(state)
        kind = type(value)
        if kind is float:
            return SUCCEEDED, value
        if kind is Result and status_of.get(value[0]) is value[0] and type(value[1]) is float:
            return value  # type: ignore[no-any-return]
        return as_result(value, node_id)

    return action


def condition(b: Builder, i: int, virtual: bool) -> Run:
    """A condition leaf: SUCCEEDED where ``pred(state)`` (or ``pred(state, arg)``) holds."""
    pred = b.leaves[i]["leaf"].fn
    assert pred is not None  # resolve_leaves(need_reference=True)
    if i in b.tree.templates:

        def condition_arg(state: Any, m: AgentMemory, arg: Any) -> tuple[Status, float]:
            return (SUCCEEDED, 0.0) if pred(state, arg) else (FAILED, 0.0)

        return condition_arg

    def condition(state: Any, m: AgentMemory) -> tuple[Status, float]:
        return (SUCCEEDED, 0.0) if pred(state) else (FAILED, 0.0)

    return condition
