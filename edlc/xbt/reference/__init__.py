"""The reference XBT interpreter: one agent at a time, obviously correct — the specification.

The tree is immutable; everything an agent remembers between ticks (which child of a sequence is
RUNNING, a parallel's finished children, repeat/retry/timeout counters, the candidates of a running
external choice, a plan's ranking, Q-tables) lives in that agent's :class:`AgentMemory` inside the
interpreter, so one :class:`Interpreter` runs any number of agents. Semantics:
``docs/xbt-semantics.md``. This package is plain Python, never compiled: it is what the batched
evaluator (:mod:`edlc.xbt.batched`) and any compiled kernel are tested against.

Layout: :mod:`~edlc.xbt.reference.base` (memory, closure type, the ``Builder`` Protocol) <-
:mod:`~edlc.xbt.reference.leaves`, :mod:`~edlc.xbt.reference.composites`,
:mod:`~edlc.xbt.reference.choice`, :mod:`~edlc.xbt.reference.decorators` (one closure per node
type) <- :mod:`~edlc.xbt.reference.compiler` <- this module.

Randomness (q_choice exploration) comes only from the ``numpy.random.Generator`` given, in a fixed
convention shared with the batched evaluator (:mod:`edlc.xbt.batched`): one *tick call* — a
:meth:`Interpreter.tick` of one agent or a :meth:`Interpreter.tick_many` of ``k`` agents — draws,
the first time any agent activates an exploring q_choice in it, one block
``rng.random((n_explore, 2, k))``; the activation of exploring q_choice number ``s`` (pre-order
among q_choices with ``epsilon > 0``) by the ``c``-th ticked agent uses ``block[s, :, c]``.
Each node runs at most once per agent per real tick, so every draw is used at most once.

Example:
    >>> from edlc.xbt import Action, Condition, Interpreter, LeafRegistry, Sequence, DictState
    >>> reg = LeafRegistry()
    >>> _ = reg.add("condition", "ready", lambda s: s["ready"])
    >>> _ = reg.add("action", "work", lambda s: 2.0)
    >>> tree = Sequence((Condition("ready"), Action("work")))
    >>> Interpreter(tree, reg).tick(DictState(ready=True))
    Result(status=<Status.SUCCEEDED: 1>, reward=2.0)
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence as Seq
from typing import Any

import numpy as np

from edlc.xbt._tree import IndexedTree, index_tree, resolve_leaves
from edlc.xbt.errors import XbtError
from edlc.xbt.leaves import LeafRegistry
from edlc.xbt.nodes import Node, QChoice, Result
from edlc.xbt.reference.base import AgentMemory, initial_slots
from edlc.xbt.reference.compiler import ReferenceCompiler
from edlc.xbt.trace import Tracer

__all__ = ["AgentMemory", "Interpreter"]

_new_result = tuple.__new__


class Interpreter:
    """Ticks one tree for any number of agents, each with its own memory.

    Args:
        tree: The root node.
        registry: Where the tree's leaf names are registered; every leaf needs its reference form.
        rng: The only source of randomness (q_choice exploration). Required when the tree has a
            q_choice with ``epsilon > 0``.
        tracer: Receives ``record(agent, node_id, status, reward)`` for every node visit of a real
            tick; ``None`` compiles an untraced tree (no cost).

    Raises:
        UnknownLeafError: A leaf is not registered (the message names the node id).
        XbtError: The tree is invalid (duplicate ids, bad parameters) or ``rng`` is missing.
    """

    def __init__(
        self,
        tree: Node,
        registry: LeafRegistry,
        rng: np.random.Generator | None = None,
        tracer: Tracer | None = None,
    ) -> None:
        self.tree: Node = tree
        self.indexed: IndexedTree = index_tree(tree)
        if self.indexed.n_explore and rng is None:
            raise XbtError("the tree has an exploring q_choice (epsilon > 0): pass rng=Generator")
        self.rng = rng
        self.tracer = tracer
        self._init = initial_slots(self.indexed)
        self._q_nodes = [i for i, n in enumerate(self.indexed.nodes) if isinstance(n, QChoice)]
        self._memory: dict[int, AgentMemory] = {}
        self._block: np.ndarray | None = None
        self._width = 1
        self._column = 0
        leaves = resolve_leaves(self.indexed, registry, need_reference=True)
        record = tracer.record if tracer is not None else None
        self._compiler = ReferenceCompiler(self.indexed, leaves, self._uniforms, record)
        self._root = self._compiler.build(0, False)

    # ------------------------------------------------------------------------------ ticking
    def tick(self, state: Any, agent: int = 0) -> Result:
        """Tick the tree once for one agent.

        Args:
            state: The agent's state (see :class:`~edlc.xbt.state.State`).
            agent: The agent id whose memory is used (created on first use).

        Returns:
            The root's :class:`Result`: its status and the reward summed over this tick.
        """
        if self._block is not None or self._width != 1:
            self._block, self._width, self._column = None, 1, 0
        m = self._memory.get(agent)
        status, reward = self._root(state, m if m is not None else self.memory(agent))
        return _new_result(Result, (status, reward))

    def tick_many(self, states: Seq[Any], agents: Seq[int] | None = None) -> list[Result]:
        """Tick several agents once each, in the given (ascending) order: one *tick call*.

        This is the reference counterpart of :meth:`BatchedEvaluator.tick
        <edlc.xbt.batched.BatchedEvaluator.tick>`: with the same generator state and the same
        agents it draws the same random block and gives the same results.

        Args:
            states: ``states[c]`` is the state of the ``c``-th agent ticked.
            agents: Agent ids, strictly ascending; default ``0..len(states)-1``.

        Returns:
            The root results, aligned with ``agents``.
        """
        ids = list(range(len(states))) if agents is None else [int(a) for a in agents]
        if len(ids) != len(states):
            raise XbtError(f"tick_many: {len(states)} states for {len(ids)} agents")
        if any(b <= a for a, b in itertools.pairwise(ids)):
            raise XbtError("tick_many: agents must be strictly ascending")
        self._block, self._width = None, len(ids)
        root, out = self._root, []
        for column, (agent, state) in enumerate(zip(ids, states, strict=True)):
            self._column = column
            status, reward = root(state, self.memory(agent))
            out.append(Result(status, reward))
        return out

    def _uniforms(self, slot: int) -> tuple[float, float]:
        """The current agent's two exploration draws for exploring q_choice ``slot``."""
        if self._block is None:
            assert self.rng is not None
            self._block = self.rng.random((self.indexed.n_explore, 2, self._width))
        return float(self._block[slot, 0, self._column]), float(self._block[slot, 1, self._column])

    # ------------------------------------------------------------------------------ memory
    def memory(self, agent: int) -> AgentMemory:
        """The memory of ``agent`` (created idle on first use)."""
        m = self._memory.get(agent)
        if m is None:
            m = AgentMemory(agent, list(self._init), {i: {} for i in self._q_nodes})
            self._memory[agent] = m
        return m

    def reset(self, agent: int | None = None, *, learning: bool = False) -> None:
        """Reset the execution memory of one agent (or all): every node becomes idle.

        Args:
            agent: The agent, or ``None`` for all agents.
            learning: Also forget the Q-tables (by default learned values are kept).
        """
        agents = list(self._memory) if agent is None else [agent]
        for a in agents:
            m = self._memory.get(a)
            if m is None:
                continue
            if learning:
                del self._memory[a]
            else:
                m.slots[:] = self._init

    def state_of(self, agent: int) -> dict[str, Any]:
        """The non-idle execution memory of ``agent``, keyed by node id (for inspection)."""
        m = self.memory(agent)
        return {
            self.indexed.ids[i]: value for i, value in enumerate(m.slots) if value != self._init[i]
        }

    def q_values(self, node_id: str, agent: int = 0) -> dict[Any, float]:
        """The Q-table ``{(key, candidate): value}`` of a q_choice node for one agent (live)."""
        i = self.indexed.index_of(node_id)
        if not isinstance(self.indexed.nodes[i], QChoice):
            raise XbtError(f"node {node_id} is not a q_choice")
        return self.memory(agent).q[i]

    @property
    def node_ids(self) -> tuple[str, ...]:
        """All node ids in pre-order."""
        return self.indexed.ids

    @property
    def agents(self) -> list[int]:
        """The agents that have memory."""
        return sorted(self._memory)
