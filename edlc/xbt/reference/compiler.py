"""The reference compiler: one closure per node, memoised, traced on real ticks when asked.

The node semantics live in :mod:`~edlc.xbt.reference.leaves`,
:mod:`~edlc.xbt.reference.composites`, :mod:`~edlc.xbt.reference.choice` and
:mod:`~edlc.xbt.reference.decorators`; this module picks the builder of each node type and wraps
the closures of real ticks with the tracer.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from edlc.xbt._tree import IndexedTree, LeafRef
from edlc.xbt.errors import XbtError
from edlc.xbt.nodes import (
    Action,
    Choice,
    Condition,
    ExternalChoice,
    Negate,
    Node,
    Parallel,
    Plan,
    QChoice,
    Repeat,
    Retry,
    Sequence,
    Status,
    SuppressFailure,
    Timeout,
    Until,
    When,
)
from edlc.xbt.reference import choice, composites, decorators, leaves
from edlc.xbt.reference.base import INACTIVE, AgentMemory, Builder, Halt, Run, initial_slots

__all__ = ["BUILDERS", "ReferenceCompiler"]

NodeBuilder = Callable[[Builder, int, bool], Run]

BUILDERS: tuple[tuple[type[Node], NodeBuilder], ...] = (
    (Action, leaves.action),
    (Condition, leaves.condition),
    (Sequence, composites.sequence),
    (Choice, composites.choice),
    (Parallel, composites.parallel),
    (QChoice, choice.q_choice),
    (ExternalChoice, choice.external_choice),
    (Plan, composites.plan),
    (Negate, decorators.negate),
    (When, decorators.when),
    (Until, decorators.until),
    (SuppressFailure, decorators.suppress_failure),
    (Repeat, decorators.repeat),
    (Retry, decorators.retry),
    (Timeout, decorators.timeout),
)
"""The builder of each node type (the first ``isinstance`` match wins)."""


class ReferenceCompiler:
    """Builds the closures of one tree (real or virtual flavour), memoised per node.

    It is the :class:`~edlc.xbt.reference.base.Builder` the node builders see.

    Args:
        tree: The indexed tree.
        leaves: Resolved leaves per node.
        uniforms: ``uniforms(slot) -> (u0, u1)``: this agent's two exploration draws of the
            current tick for the exploring q_choice in row ``slot`` of the random block.
        record: The tracer's ``record`` (real ticks only), or ``None`` for no tracing.
    """

    def __init__(
        self,
        tree: IndexedTree,
        leaves: list[dict[str, LeafRef]],
        uniforms: Callable[[int], tuple[float, float]],
        record: Callable[[int, str, Status, float], None] | None,
    ) -> None:
        self.tree = tree
        self.leaves = leaves
        self.init = initial_slots(tree)
        self.uniforms = uniforms
        self.record = record
        self._built: dict[tuple[int, bool], Run] = {}

    def build(self, i: int, virtual: bool) -> Run:
        """The closure of node ``i`` (virtual: greedy, no learning, untraced)."""
        key = (i, virtual)
        if key not in self._built:
            run = self._make(i, virtual)
            if self.record is not None and not virtual:
                run = self._traced(run, self.tree.ids[i], i in self.tree.templates)
            self._built[key] = run
        return self._built[key]

    def halter(self, i: int, traced: bool = False) -> Halt:
        """A function resetting the memory of node ``i``'s subtree (``i`` included).

        With ``traced`` (and a tracer), halts in real memory are recorded as
        ``(agent, id, INACTIVE, 0.0)``.
        """
        lo, hi, init = i, self.tree.end[i], self.init
        idle = init[lo:hi]
        record, node_id = self.record, self.tree.ids[i]

        if traced and record is not None:

            def traced_halt(m: AgentMemory) -> None:
                m.slots[lo:hi] = idle
                if not m.virtual:
                    record(m.agent, node_id, INACTIVE, 0.0)

            return traced_halt

        def halt(m: AgentMemory) -> None:
            m.slots[lo:hi] = idle

        return halt

    def _traced(self, run: Run, node_id: str, template: bool) -> Run:
        record = self.record
        assert record is not None
        if template:

            def traced_template(state: Any, m: AgentMemory, arg: Any) -> tuple[Status, float]:
                status, reward = run(state, m, arg)
                record(m.agent, node_id, status, reward)
                return status, reward

            return traced_template

        def traced(state: Any, m: AgentMemory) -> tuple[Status, float]:
            status, reward = run(state, m)
            record(m.agent, node_id, status, reward)
            return status, reward

        return traced

    def _make(self, i: int, virtual: bool) -> Run:
        node = self.tree.nodes[i]
        for cls, builder in BUILDERS:
            if isinstance(node, cls):
                return builder(self, i, virtual)
        raise XbtError(f"node {self.tree.ids[i]}: unsupported node type {type(node).__name__}")
