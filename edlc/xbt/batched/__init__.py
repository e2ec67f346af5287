"""The batched XBT evaluator: one tick of one tree for many agents at once, over numpy arrays.

:class:`BatchedEvaluator` gives exactly the results of the reference
:class:`~edlc.xbt.reference.Interpreter` (same statuses, rewards, traces, Q-tables and random
draws) while doing per-node rather than per-agent work: a sorted ``int64`` array of agent indices
flows down the tree, each node splits it into status groups with numpy masks, and all execution
memory is kept in per-node arrays indexed by agent (resume positions, counters, candidate lists,
plan rankings, Q-tables). When all leaves have batched forms no Python code runs per agent.

Conventions world authors follow (see :mod:`edlc.xbt.leaves` and :mod:`edlc.xbt.state`):

* ``ctx`` is a :class:`~edlc.xbt.state.BatchedContext`: ``ctx.agent(i)`` (a per-agent state, for
  reference-only leaves) and ``ctx.virtual()`` (used by plan nodes, once per child ranked).
* batched leaves are called with a sorted, non-empty ``int64`` array ``agents``; they return arrays
  aligned with it, which the evaluator reads but never writes.
* q_choice keys and candidates are non-negative integers in batched mode. The Q-table of each
  q_choice is a dense ``float64`` array ``(n_agents, n_keys, n_candidates)`` that grows on demand
  (capacities double) — memory ``8 * n_agents * n_keys * n_candidates`` bytes; pass
  ``q_shape={node_id: (n_keys, n_candidates)}`` to size it up front.

Randomness follows the convention of :mod:`edlc.xbt.reference`: a tick of ``k`` agents draws one
block ``rng.random((n_explore, 2, k))`` the first time an exploring q_choice is activated in it.

Layout: :mod:`~edlc.xbt.batched.base` (kernel type, memory banks, Q-tables, the ``Builder``
Protocol) <- :mod:`~edlc.xbt.batched.leaves` (calling leaves) <-
:mod:`~edlc.xbt.batched.composites`, :mod:`~edlc.xbt.batched.choice`,
:mod:`~edlc.xbt.batched.decorators` (one kernel per node type) <- this module.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import numpy as np

from edlc.xbt._tree import IndexedTree, LeafRef, index_tree, resolve_leaves
from edlc.xbt.batched import choice, composites, decorators
from edlc.xbt.batched.base import Bank, Builder, Halt, Kernel, QTable
from edlc.xbt.batched.leaves import action_kernel, condition_kernel
from edlc.xbt.errors import XbtError
from edlc.xbt.leaves import LeafRegistry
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
    SuppressFailure,
    Timeout,
    Until,
    When,
)
from edlc.xbt.trace import BatchTracer, Tracer, as_batch_tracer

__all__ = ["MAKERS", "BatchedEvaluator", "QTable"]

NodeMaker = Callable[[Builder, int, int], Kernel]

MAKERS: tuple[tuple[type[Node], NodeMaker], ...] = (
    (Sequence, composites.sequence),
    (Choice, composites.choice),
    (Parallel, composites.parallel),
    (Plan, composites.plan),
    (QChoice, choice.q_choice),
    (ExternalChoice, choice.external_choice),
    (Negate, decorators.negate),
    (SuppressFailure, decorators.suppress_failure),
    (When, decorators.when),
    (Until, decorators.until),
    (Repeat, decorators.repeat),
    (Retry, decorators.retry),
    (Timeout, decorators.timeout),
)
"""The kernel maker of each inner node type (leaves: :mod:`~edlc.xbt.batched.leaves`)."""


class BatchedEvaluator:
    """Ticks one tree for ``n_agents`` agents at once with the reference semantics.

    Args:
        tree: The root node.
        registry: The leaves; batched forms are used where registered, else the reference form
            is called per agent with ``ctx.agent(i)``.
        n_agents: Number of agents (agent ids are ``0..n_agents-1``).
        rng: The only source of randomness; required when the tree has an exploring q_choice.
        tracer: A :class:`~edlc.xbt.trace.BatchTracer` (or a per-visit
            :class:`~edlc.xbt.trace.Tracer`, adapted); ``None`` compiles an untraced tree.
        q_shape: Optional initial ``(n_keys, n_candidates)`` of q_choice tables, by node id.
        validate: Check the shapes and status values leaves return (a few reductions per call).
    """

    mode: ClassVar[str] = "batched"
    """The engine's name (see :func:`edlc.xbt.engines.make_evaluator`)."""

    def __init__(
        self,
        tree: Node,
        registry: LeafRegistry,
        n_agents: int,
        rng: np.random.Generator | None = None,
        tracer: Tracer | BatchTracer | None = None,
        *,
        q_shape: Mapping[str, tuple[int, int]] | None = None,
        validate: bool = True,
    ) -> None:
        if n_agents < 1:
            raise XbtError(f"n_agents must be >= 1, got {n_agents}")
        self.tree = tree
        self.indexed: IndexedTree = index_tree(tree)
        if self.indexed.n_explore and rng is None:
            raise XbtError("the tree has an exploring q_choice (epsilon > 0): pass rng=Generator")
        self.n_agents = n_agents
        self.rng = rng
        self.validate = validate
        self.leaves: list[dict[str, LeafRef]] = resolve_leaves(
            self.indexed, registry, need_reference=False
        )
        self._record = as_batch_tracer(tracer).record_batch if tracer is not None else None
        self.arange = np.arange(n_agents, dtype=np.int64)
        self._banks: list[Bank] = []
        shapes = dict(q_shape or {})
        self.q_tables: dict[int, QTable] = {}
        for i, node in enumerate(self.indexed.nodes):
            if isinstance(node, QChoice):
                shape = shapes.pop(self.indexed.ids[i], (1, 1))
                self.q_tables[i] = QTable(n_agents, node.initial, shape)
        if shapes:
            raise XbtError(f"q_shape names no q_choice: {', '.join(sorted(shapes))}")
        self._built: dict[tuple[int, int], Kernel] = {}
        self._block: np.ndarray | None = None
        self._tick_agents = self.arange
        self._columns: np.ndarray | None = None
        self._status = np.zeros(n_agents, np.int8)
        self._reward = np.zeros(n_agents, np.float64)
        self._root = self.build(0, 0)

    # ------------------------------------------------------------------------------ ticking
    def tick(self, ctx: Any, agents: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Tick the tree once for all agents (or a subset): one *tick call*.

        Args:
            ctx: The batched context (see :class:`~edlc.xbt.state.BatchedContext`).
            agents: Strictly ascending agent ids to tick; ``None`` ticks all.

        Returns:
            ``(status int8[n_agents], reward float64[n_agents])``; agents not ticked have status
            ``INACTIVE`` (0) and reward 0. The arrays are reused by the next tick: copy to keep.
        """
        if agents is None:
            agents = self.arange
        else:
            agents = np.asarray(agents, dtype=np.int64)
            if agents.ndim != 1 or (
                len(agents)
                and (agents[0] < 0 or agents[-1] >= self.n_agents or np.any(np.diff(agents) <= 0))
            ):
                raise XbtError(f"agents must be strictly ascending ids in [0, {self.n_agents})")
        self._block, self._tick_agents, self._columns = None, agents, None
        status, reward = self._status, self._reward
        if len(agents) == self.n_agents:
            st, rw = self._root(ctx, agents)
            status[:], reward[:] = st, rw
        else:
            status.fill(0)
            reward.fill(0.0)
            if len(agents):
                st, rw = self._root(ctx, agents)
                status[agents], reward[agents] = st, rw
        return status, reward

    def uniforms(self, slot: int, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The two exploration draws of ``agents`` for exploring q_choice ``slot`` this tick."""
        if self._block is None:
            assert self.rng is not None
            self._block = self.rng.random((self.indexed.n_explore, 2, len(self._tick_agents)))
        if len(self._tick_agents) == self.n_agents:
            cols = agents
        else:
            if self._columns is None:
                self._columns = np.zeros(self.n_agents, np.int64)
                self._columns[self._tick_agents] = np.arange(len(self._tick_agents))
            cols = self._columns[agents]
        return self._block[slot, 0, cols], self._block[slot, 1, cols]

    # ------------------------------------------------------------------------------ memory
    def bank(self, depth: int) -> Bank:
        """The memory bank of a depth (0: real; ``d >= 1``: plan-ranking scratch)."""
        while len(self._banks) <= depth:
            self._banks.append(Bank(self.n_agents, len(self.indexed.nodes)))
        return self._banks[depth]

    def reset(self, agents: np.ndarray | None = None, *, learning: bool = False) -> None:
        """Make every node idle for these agents (default all); ``learning`` also resets Q."""
        sel = self.arange if agents is None else np.asarray(agents, dtype=np.int64)
        for bank in self._banks:
            bank.halter(0, len(self.indexed.nodes))(sel)
        if learning:
            for table in self.q_tables.values():
                table.values[sel] = table.initial

    def q_table(self, node_id: str) -> QTable:
        """The :class:`QTable` of a q_choice node (live)."""
        i = self.indexed.index_of(node_id)
        if i not in self.q_tables:
            raise XbtError(f"node {node_id} is not a q_choice")
        return self.q_tables[i]

    # ------------------------------------------------------------------------------ compiling
    def buffers(self) -> tuple[np.ndarray, np.ndarray]:
        """Fresh output buffers (status, reward) of length ``n_agents`` for one kernel."""
        return np.empty(self.n_agents, np.int8), np.empty(self.n_agents, np.float64)

    def halter(self, i: int, depth: int, traced: bool = False) -> Halt:
        """``halt(agents)``: reset node ``i``'s subtree in the bank of ``depth``.

        With ``traced`` (depth 0 and a tracer), each halt is also recorded as a batch of halt
        records ``(id of i, agents, INACTIVE, 0.0)`` (see :mod:`edlc.xbt.trace`).
        """
        halt = self.bank(depth).halter(i, self.indexed.end[i])
        record = self._record
        if not traced or record is None or depth:
            return halt
        node_id = self.indexed.ids[i]

        def traced_halt(agents: np.ndarray) -> None:
            halt(agents)
            k = len(agents)
            record(node_id, agents.copy(), np.zeros(k, np.int8), np.zeros(k, np.float64))

        return traced_halt

    def build(self, i: int, depth: int) -> Kernel:
        """The kernel of node ``i`` at depth ``depth`` (memoised; traced at depth 0 if on)."""
        key = (i, depth)
        if key not in self._built:
            kernel = self._make(i, depth)
            if self._record is not None and depth == 0:
                kernel = _traced(kernel, self._record, self.indexed.ids[i])
            self._built[key] = kernel
        return self._built[key]

    def _make(self, i: int, depth: int) -> Kernel:
        node, node_id = self.indexed.nodes[i], self.indexed.ids[i]
        template = i in self.indexed.templates
        if isinstance(node, Action):
            return action_kernel(self.leaves[i]["leaf"], node_id, template, self.validate)
        if isinstance(node, Condition):
            return condition_kernel(self.leaves[i]["leaf"], node_id, template, self.validate)
        for cls, maker in MAKERS:
            if isinstance(node, cls):
                return maker(self, i, depth)
        raise XbtError(f"node {node_id}: unsupported node type {type(node).__name__}")


def _traced(kernel: Kernel, record: Callable[..., None], node_id: str) -> Kernel:
    def traced(ctx: Any, agents: np.ndarray, *args: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        st, rw = kernel(ctx, agents, *args)
        record(node_id, agents.copy(), np.array(st, np.int8), np.array(rw, np.float64))
        return st, rw

    return traced
