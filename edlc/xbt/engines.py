"""The swarm engines: the per-agent reference loop, the batched evaluator, and the auto choice.

Both engines tick a :class:`~edlc.xbt.state.BatchedContext` with the same call,
``tick(ctx, agents=None) -> (status int8[n_agents], reward float64[n_agents])``, and give identical
results (the differential guarantee); both satisfy :class:`Engine`. :class:`ReferenceSwarm` loops
over agents with the reference interpreter on ``ctx.agent(i)``;
:class:`~edlc.xbt.batched.BatchedEvaluator` runs each node once for all agents.
:func:`make_evaluator` (the one way to make an engine by name) returns the faster one for the swarm
size: the per-agent loop below :data:`AUTO_THRESHOLD` agents when every leaf has a reference form,
the batched evaluator otherwise.
"""

from __future__ import annotations

from typing import Any, ClassVar, Protocol

import numpy as np

from edlc.xbt._tree import index_tree, node_leaves
from edlc.xbt.batched import BatchedEvaluator
from edlc.xbt.errors import XbtError
from edlc.xbt.leaves import LeafRegistry
from edlc.xbt.nodes import Node
from edlc.xbt.reference import Interpreter
from edlc.xbt.trace import BatchTracer, Tracer

__all__ = ["AUTO_THRESHOLD", "ENGINE_MODES", "Engine", "ReferenceSwarm", "make_evaluator"]

ENGINE_MODES = ("auto", "batched", "reference")
"""The values of ``mode`` in :func:`make_evaluator` (plain strings, as in configs and the CLI)."""

AUTO_THRESHOLD = 24
"""Below this many agents the per-agent loop is used. Measured with ``benchmarks/xbt_batched.py``
(17-node rescue tree, numpy world): the batched evaluator costs ~0.3-0.4 ms per tick plus ~0.1 us
per agent, the per-agent loop ~6 us per agent; they cross at ~20-25 agents (at 16 agents the loop
was ~1.4x faster, at 32 the batched evaluator ~1.3x, at 50 ~1.2x; see ``docs/xbt-semantics.md``)."""


class Engine(Protocol):
    """What both engines offer: :class:`ReferenceSwarm` and ``BatchedEvaluator``.

    Attributes:
        mode: ``"reference"`` or ``"batched"``: which engine this is.
        n_agents: Number of agents (agent ids are ``0..n_agents-1``).
    """

    mode: ClassVar[str]
    n_agents: int

    def tick(self, ctx: Any, agents: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Tick all agents (or a subset) once: ``(status int8[N], reward float64[N])``."""
        ...

    def reset(self, agents: np.ndarray | None = None, *, learning: bool = False) -> None:
        """Make every node idle for these agents (default all); ``learning`` also resets Q."""
        ...


class ReferenceSwarm:
    """The reference interpreter driven over a batched context, agent by agent in id order.

    Args:
        tree: The root node.
        registry: The leaves (reference forms are used, with ``ctx.agent(i)`` as the state).
        n_agents: Number of agents.
        rng: Source of randomness (see :class:`~edlc.xbt.reference.Interpreter`).
        tracer: A per-visit :class:`~edlc.xbt.trace.Tracer`, or ``None``.
    """

    mode: ClassVar[str] = "reference"

    def __init__(
        self,
        tree: Node,
        registry: LeafRegistry,
        n_agents: int,
        rng: np.random.Generator | None = None,
        tracer: Tracer | None = None,
    ) -> None:
        if n_agents < 1:
            raise XbtError(f"n_agents must be >= 1, got {n_agents}")
        self.n_agents = n_agents
        self.interpreter = Interpreter(tree, registry, rng, tracer)
        self._all = list(range(n_agents))
        self._status = np.zeros(n_agents, np.int8)
        self._reward = np.zeros(n_agents, np.float64)

    def tick(self, ctx: Any, agents: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Tick all agents (or the strictly ascending ``agents``) once; arrays reused per tick."""
        ids = self._all if agents is None else np.asarray(agents, np.int64).tolist()
        if ids and (ids[0] < 0 or ids[-1] >= self.n_agents):
            raise XbtError(f"agents must be strictly ascending ids in [0, {self.n_agents})")
        results = self.interpreter.tick_many([ctx.agent(a) for a in ids], ids)
        status, reward = self._status, self._reward
        if agents is not None:
            status.fill(0)
            reward.fill(0.0)
        for a, (st, rw) in zip(ids, results, strict=True):
            status[a], reward[a] = st, rw
        return status, reward

    def reset(self, agents: np.ndarray | None = None, *, learning: bool = False) -> None:
        """Make every node idle for these agents (default all); ``learning`` also resets Q."""
        ids = self._all if agents is None else np.asarray(agents, np.int64).tolist()
        for a in ids:
            self.interpreter.reset(a, learning=learning)


def _all_reference(tree: Node, registry: LeafRegistry) -> bool:
    for node in index_tree(tree).nodes:
        for kind, name in node_leaves(node).values():
            if not registry.has(kind, name) or registry.get(kind, name).fn is None:
                return False
    return True


def make_evaluator(
    tree: Node,
    registry: LeafRegistry,
    n_agents: int,
    rng: np.random.Generator | None = None,
    tracer: Tracer | BatchTracer | None = None,
    *,
    mode: str = "auto",
    threshold: int = AUTO_THRESHOLD,
    **batched_options: Any,
) -> ReferenceSwarm | BatchedEvaluator:
    """One of the two engines, chosen by swarm size; both give identical results.

    Args:
        tree: The root node.
        registry: The leaves.
        n_agents: Number of agents.
        rng: Source of randomness.
        tracer: A tracer (per-visit or batched; see :mod:`edlc.xbt.trace`), or ``None``.
        mode: ``"auto"`` (by ``threshold``), ``"batched"`` or ``"reference"``.
        threshold: Agent count from which ``"auto"`` picks the batched evaluator.
        **batched_options: Passed to :class:`~edlc.xbt.batched.BatchedEvaluator` (``q_shape``,
            ``validate``).

    Returns:
        The :class:`ReferenceSwarm` or :class:`~edlc.xbt.batched.BatchedEvaluator` (an
        :class:`Engine`; its ``mode`` says which).

    Raises:
        XbtError: ``mode`` is unknown, or the reference engine gets a tracer without ``record``.
    """
    if mode not in ENGINE_MODES:
        raise XbtError(f"mode must be auto, batched or reference, got {mode!r}")
    if mode == "auto":
        small = n_agents < threshold and _all_reference(tree, registry)
        mode = "reference" if small else "batched"
    if mode == "reference":
        if tracer is not None and not isinstance(tracer, Tracer):
            raise XbtError("the reference engine needs a per-visit tracer (with record())")
        return ReferenceSwarm(tree, registry, n_agents, rng, tracer)
    return BatchedEvaluator(tree, registry, n_agents, rng, tracer, **batched_options)
