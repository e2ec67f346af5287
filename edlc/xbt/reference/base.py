"""What every reference node builder shares: the memory, the closure type and the builder Protocol.

Each node compiles to ``run(state, mem) -> (status, reward)`` (a template leaf under an external
choice to ``run(state, mem, arg)``). ``mem`` is the agent's :class:`AgentMemory`; node ``i`` keeps
its execution memory in ``mem.slots[i]`` and resets it to ``init[i]`` when it finishes. Halting a
subtree is ``mem.slots[lo:hi] = init[lo:hi]``. Statuses are always :class:`Status` members, so
they are compared with ``is``. The semantics are documented in ``docs/xbt-semantics.md``.

The node modules (:mod:`~edlc.xbt.reference.leaves`, :mod:`~edlc.xbt.reference.composites`,
:mod:`~edlc.xbt.reference.choice`, :mod:`~edlc.xbt.reference.decorators`) depend only on this
module: they see the compiler through :class:`Builder`, so the imports form a DAG.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from edlc.xbt._tree import IndexedTree, LeafRef
from edlc.xbt.errors import XbtError
from edlc.xbt.nodes import Choice, Repeat, Retry, Sequence, Status, Timeout

__all__ = [
    "FAILED",
    "INACTIVE",
    "LEAF_STATUS",
    "RUNNING",
    "SUCCEEDED",
    "AgentMemory",
    "Builder",
    "Halt",
    "Run",
    "as_result",
    "children",
    "initial_slots",
    "only_child",
]

INACTIVE, SUCCEEDED, FAILED, RUNNING = (
    Status.INACTIVE,
    Status.SUCCEEDED,
    Status.FAILED,
    Status.RUNNING,
)
LEAF_STATUS = {1: SUCCEEDED, 2: FAILED, 3: RUNNING}
"""The statuses a leaf may return, by value (``INACTIVE`` is not one)."""

Run = Callable[..., tuple[Status, float]]
"""A node's closure: ``run(state, mem)`` (``run(state, mem, arg)`` for a template leaf)."""


class AgentMemory:
    """One agent's execution memory (``slots``, by node index) and its Q-tables.

    Attributes:
        agent: The agent id (passed to the tracer).
        slots: Per node, its execution memory (the initial value when the node is idle).
        q: Per q_choice node index, its table ``{(key, candidate): value}``.
        virtual: Whether this is scratch memory of a virtual (plan-ranking) tick.
    """

    __slots__ = ("agent", "q", "slots", "virtual")

    def __init__(
        self, agent: int, slots: list[Any], q: dict[int, dict[Any, float]], virtual: bool = False
    ) -> None:
        self.agent = agent
        self.slots = slots
        self.q = q
        self.virtual = virtual


Halt = Callable[[AgentMemory], None]
"""``halt(mem)``: reset one subtree's memory in ``mem``."""


class Builder(Protocol):
    """What a node builder needs from the compiler (a ``ReferenceCompiler``).

    Attributes:
        tree: The indexed tree.
        leaves: Resolved leaves per node.
        init: The idle memory of every node (see :func:`initial_slots`).
        uniforms: ``uniforms(slot) -> (u0, u1)``: this agent's two exploration draws of the
            current tick for the exploring q_choice in row ``slot`` of the random block.
    """

    tree: IndexedTree
    leaves: list[dict[str, LeafRef]]
    init: list[Any]
    uniforms: Callable[[int], tuple[float, float]]

    def build(self, i: int, virtual: bool) -> Run:
        """The closure of node ``i`` (virtual: greedy, no learning, untraced)."""
        ...

    def halter(self, i: int, traced: bool = False) -> Halt:
        """A function resetting the memory of node ``i``'s subtree (``i`` included).

        With ``traced``, the halt of a real tick is also recorded: ``(agent, id of i, INACTIVE,
        0.0)`` (the halt record; see :mod:`edlc.xbt.trace`).
        """
        ...


def initial_slots(tree: IndexedTree) -> list[Any]:
    """The idle memory of every node: 0 for counters/resume indices, ``None`` otherwise."""
    counters = Sequence | Choice | Repeat | Retry | Timeout
    return [0 if isinstance(node, counters) else None for node in tree.nodes]


def as_result(value: Any, node_id: str) -> tuple[Status, float]:
    """Normalise an action's return value (reward, Status or Result) to ``(Status, float)``."""
    kind = type(value)
    if kind is float or kind is int:
        return SUCCEEDED, float(value)
    if isinstance(value, tuple):
        status, reward = value
        checked = LEAF_STATUS.get(status)
        if checked is None:
            raise XbtError(f"node {node_id}: action returned invalid status {status!r}")
        return checked, float(reward)
    if isinstance(value, Status):
        checked = LEAF_STATUS.get(value)
        if checked is None:
            raise XbtError(f"node {node_id}: action returned invalid status {value!r}")
        return checked, 0.0
    if isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool):
        return SUCCEEDED, float(value)
    raise XbtError(
        f"node {node_id}: action returned {kind.__name__}; expected a reward, Status or Result"
    )


def children(b: Builder, i: int, virtual: bool) -> list[Run]:
    """The closures of node ``i``'s children, in order."""
    return [b.build(c, virtual) for c in b.tree.children[i]]


def only_child(b: Builder, i: int, virtual: bool) -> Run:
    """The closure of node ``i``'s single child (decorators, external choices)."""
    return b.build(b.tree.children[i][0], virtual)
