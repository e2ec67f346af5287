"""The compiled engine of the RL(Q) design (``rescue-q``): its tree as one numba kernel per tick.

:class:`CompiledRescueQ` ticks a :class:`~edlc.sim.rescue.leaves.RescueSwarm` through the tree of
``edlc/data/xbt/rescue-q.json`` with the result of the batched evaluator, bit for bit (statuses,
XBT rewards, arrays, events, samples, Q-values and the XBT's random draws; the engine differential
tests compare whole recordings), as :class:`~edlc.sim.rescue.compiled.CompiledRescue` does for the
plan-following design:

1. the home branch, for the robots at home, with the batched leaves (``home_visit``: the school's
   visit; ``drop_off`` for those carrying a victim);
2. when any other robot reaches a ``move`` q_choice this tick, the XBT's exploration block
   ``rng.random((n_explore, 2, N))``: the batched evaluator's one draw per tick, made exactly when
   it makes it;
3. everything below the home branch for all other robots in one call of the compiled
   :func:`~edlc.sim.rescue.kernels.rescue_q_tick`, in robot order.

The Q-values of both q_choice nodes live in a :class:`QStore`, a few columns per key (the
candidates a node has), not the batched evaluator's dense ``(N, keys, candidates)`` tables (a
tenth of their memory in the paper world). :meth:`CompiledRescueQ.q_table` gives a node's table as
the batched evaluator's :class:`~edlc.xbt.batched.base.QTable`: the same shape (the power of two
it would have grown to by now) and the same values, as a copy.
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from typing import TYPE_CHECKING, Any, ClassVar, cast

import numpy as np

from edlc._jit import JIT, announce_compile
from edlc.sim.rescue.kernels import (
    SEEN_ANY,
    SEEN_CAND,
    SEEN_KEY,
    max_events_per_robot,
    register_candidates,
    rescue_q_tick,
)
from edlc.sim.rescue.structs import Scratch, events_for, kernel_args, scratch_for
from edlc.xbt._tree import index_tree
from edlc.xbt.batched.base import QTable
from edlc.xbt.errors import XbtError
from edlc.xbt.io import loads
from edlc.xbt.nodes import QChoice

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.sim.graph import NavGraph
    from edlc.sim.rescue.arrays import SwarmArrays
    from edlc.sim.rescue.leaves import RescueSwarm
    from edlc.xbt.nodes import Node

__all__ = ["CompiledRescueQ", "QStore", "rescue_q_design"]


@cache
def rescue_q_design() -> Node:
    """The root of the bundled RL(Q) tree (``edlc/data/xbt/rescue-q.json``), the one compiled."""
    text = resources.files("edlc").joinpath("data/xbt/rescue-q.json").read_text()
    return loads(text, "json", filename="rescue-q.json").root


def _pow2_at_least(n: int) -> int:
    """The smallest power of two ``>= n`` (at least 1): the sizes a batched Q-table grows to."""
    size = 1
    while size < n:
        size *= 2
    return size


class QStore:
    """The Q-values of both q_choice nodes, a few columns per key: ``q[b, robot, key, column]``.

    A key is ``node * K + target``; the candidates met at a node (its out-neighbours, the plans'
    hops from it) get a column there on first sight (:func:`~edlc.sim.rescue.kernels.
    register_candidates`, ``slot_of[node, candidate]``), so the store holds ``N * n * K`` times
    the most candidates of a node, where a dense ``(N, keys, candidates)`` table holds ``n`` per
    key. :meth:`dense` gives a node's values as the batched evaluator's table.

    Args:
        n_agents: Swarm size.
        initial: Each node's value of unseen entries.
    """

    def __init__(self, n_agents: int, initial: list[float]) -> None:
        self.n_agents = n_agents
        self.initial = initial
        self.n_targets = 1
        self.slot_of = np.full((0, 0), -1, np.int32)
        self.n_known = np.zeros(0, np.int64)
        self.q = self._fresh(1, 1)

    def _fresh(self, keys: int, columns: int) -> np.ndarray:
        q = np.empty((len(self.initial), self.n_agents, keys, columns))
        for b, initial in enumerate(self.initial):
            q[b] = initial
        return q

    def fit(self, n_nodes: int, n_targets: int) -> None:
        """Hold the keys of ``n_nodes`` nodes and ``n_targets`` targets (keeping what is known)."""
        old_n = self.slot_of.shape[0]
        if n_nodes <= old_n and n_targets == self.n_targets:
            return
        if old_n and n_targets != self.n_targets:
            raise XbtError("the compiled RL(Q) engine: the number of targets changed")
        slot_of = np.full((n_nodes, n_nodes), -1, np.int32)
        slot_of[:old_n, :old_n] = self.slot_of
        n_known = np.zeros(n_nodes, np.int64)
        n_known[:old_n] = self.n_known
        self.slot_of, self.n_known, self.n_targets = slot_of, n_known, n_targets
        self._grow(n_nodes * n_targets, self.q.shape[3])

    def _grow(self, keys: int, columns: int) -> None:
        """At least ``keys`` keys and ``columns`` columns, keeping the values."""
        old = self.q
        _, _, old_keys, old_columns = old.shape
        if keys <= old_keys and columns <= old_columns:
            return
        self.q = self._fresh(max(keys, old_keys), max(columns, old_columns))
        self.q[:, :, :old_keys, :old_columns] = old

    def register(self, arrays: SwarmArrays, tables: np.ndarray, graph: NavGraph) -> None:
        """Give every candidate a robot can try this tick its column (growing the store)."""
        most = register_candidates(
            arrays.node, arrays.plan, tables, graph.indptr, graph.indices, self.slot_of,
            self.n_known,
        )  # fmt: skip
        if most > self.q.shape[3]:
            self._grow(0, _pow2_at_least(most))

    def reset(self, agents: Any) -> None:
        """Set the Q-values of these robots to each node's initial value."""
        for b, initial in enumerate(self.initial):
            self.q[b, agents] = initial

    def dense(self, b: int, keys: int, candidates: int) -> np.ndarray:
        """Node ``b``'s values as a dense ``(N, keys, candidates)`` table (a copy)."""
        values = np.full((self.n_agents, keys, candidates), self.initial[b])
        node, cand = np.nonzero(self.slot_of >= 0)
        column = self.slot_of[node, cand]
        for t in range(self.n_targets):
            key = node * self.n_targets + t
            ok = (key < keys) & (cand < candidates)
            values[:, key[ok], cand[ok]] = self.q[b][:, key[ok], column[ok]]
        return values


class CompiledRescueQ:
    """The RL(Q) rescue tree of a swarm as a compiled kernel (an :class:`~edlc.xbt.engines.Engine`).

    Args:
        tree: The design's root: the bundled RL(Q) design (:func:`rescue_q_design`).
        n_agents: Swarm size.
        rng: The XBT's own draws (the q_choice exploration), as the batched evaluator's.
    """

    mode: ClassVar[str] = "compiled"
    jit: ClassVar[bool] = JIT
    """Whether the kernel is compiled (``False`` under ``EDLC_NO_JIT=1``: plain Python)."""

    def __init__(self, tree: Node, n_agents: int, rng: np.random.Generator) -> None:
        if n_agents < 1:
            raise XbtError(f"n_agents must be >= 1, got {n_agents}")
        indexed = index_tree(tree)
        q_nodes = [i for i, n in enumerate(indexed.nodes) if isinstance(n, QChoice)]
        if len(q_nodes) != 2:
            raise XbtError("the compiled RL(Q) engine runs the bundled rescue-q design only")
        announce_compile(rescue_q_tick, "the compiled engine's RL(Q) tick kernel")
        self.n_agents = n_agents
        self.rng = rng
        self._indexed = indexed
        self._q_nodes = q_nodes  # pre-order: the return branch's move, then the explore branch's
        nodes = [cast(QChoice, indexed.nodes[i]) for i in q_nodes]
        self._slot = np.array([indexed.explore_slot.get(i, -1) for i in q_nodes], np.int64)
        self._epsilon = np.array([n.epsilon for n in nodes], np.float64)
        self._alpha = np.array([n.alpha for n in nodes], np.float64)
        self._need = np.ones((2, 2), np.int64)  # per node: keys, candidates its table must hold
        self._seen = np.zeros((2, 3), np.int64)
        self._store = QStore(n_agents, [float(n.initial) for n in nodes])
        self._no_draws = np.zeros((1, 2, 1))
        self._done = np.zeros(n_agents, bool)
        self._status = np.zeros(n_agents, np.int8)
        self._reward = np.zeros(n_agents, np.float64)
        self._graph: NavGraph | None = None
        self._per_robot = 0
        self._scratch = self._new_scratch(0)
        self._events = events_for(0)
        self._buffers = (tuple(self._events), tuple(self._scratch))  # as the kernel takes them

    def _new_scratch(self, width: int) -> Scratch:
        """The kernel's buffers, over the engine's own outputs."""
        return scratch_for(
            self.n_agents, width, status=self._status, done=self._done, xbt_reward=self._reward
        )

    # -- sizes ----------------------------------------------------------------------------------
    def _fit(self, graph: NavGraph, n_targets: int) -> None:
        """Size the scratch and event buffers and the Q-values for this graph."""
        self._graph = graph
        degree = int(graph.out_degree().max()) if graph.n_nodes else 0
        self._per_robot = max_events_per_robot(degree)
        self._scratch = self._new_scratch(degree + 1)
        self._events = events_for(self.n_agents * self._per_robot)
        self._buffers = (tuple(self._events), tuple(self._scratch))  # as the kernel takes them
        self._store.fit(graph.n_nodes, n_targets)

    # -- ticking --------------------------------------------------------------------------------
    def tick(
        self, ctx: RescueSwarm, agents: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Tick every robot once: ``(status int8[N], XBT reward float64[N])`` (arrays reused)."""
        if agents is not None:
            raise XbtError("the compiled engine ticks the whole swarm (agents=None)")
        arrays, world = ctx.arrays, ctx.world
        graph = world.graph
        if graph is not self._graph:
            self._fit(graph, len(world.targets))
        status, xbt_reward = self._status, self._reward
        self._home_branch(ctx, graph.home)
        samples = ctx.samples
        needed = int(np.maximum.reduce(samples.count)) + self._per_robot
        if needed > samples.capacity:
            samples.grow(needed)
        school = ctx.school
        tables = school.plan_tables()
        store = self._store
        store.register(arrays, tables, graph)
        xu = self._draws(ctx)
        seen = self._seen
        seen[:, SEEN_KEY] = -1
        seen[:, SEEN_CAND] = -1
        seen[:, SEEN_ANY] = 0
        learner = (
            store.q,
            store.slot_of,
            xu,
            self._slot,
            self._epsilon,
            self._alpha,
            seen,
        )  # QLearner
        n_events = rescue_q_tick(
            *kernel_args(ctx, costs=True),
            *self._buffers,
            learner,
        )
        if n_events:
            ev = self._events
            ctx.events.extend(
                ev.robot[:n_events].copy(), ev.kind[:n_events].copy(), ev.value[:n_events].copy()
            )
        self._grow_tables()
        return status, xbt_reward

    def _home_branch(self, ctx: RescueSwarm, home: int) -> None:
        """The home branch with the batched leaves; marks the robots it finished as ``done``.

        As in :meth:`CompiledRescue.tick <edlc.sim.rescue.compiled.CompiledRescue.tick>`; the
        robots that deliver a victim SUCCEED with the XBT reward ``0.0 + drop-off`` (the
        sequence's sum), the others go on below it.
        """
        arrays, done = ctx.arrays, self._done
        done.fill(False)
        self._status.fill(1)  # SUCCEEDED: the robots done at home; the kernel writes the others
        at_home = (arrays.node == home).nonzero()[0]
        if at_home.size:
            ctx.home_visit(at_home)
            delivering = at_home[arrays.carrying[at_home]]
            if delivering.size:
                _, dropped = ctx.drop_off(delivering)
                done[delivering] = True
                self._reward[delivering] = 0.0 + dropped

    def _draws(self, ctx: RescueSwarm) -> np.ndarray:
        """The XBT's exploration block, drawn when a robot reaches a q_choice (as batched).

        Every robot that does not finish at home or by picking up a victim reaches one of the two
        ``move`` nodes; the batched evaluator draws ``(n_explore, 2, N)`` uniforms the first time
        an exploring q_choice is activated in a tick.
        """
        n_explore = self._indexed.n_explore
        if not n_explore:
            return self._no_draws
        arrays = ctx.arrays
        picks = ctx.world.site_mask[arrays.node] & (ctx.random.locate < ctx.locate_p)
        picks &= ~arrays.carrying
        if not (~self._done & ~picks).any():
            return self._no_draws
        return self.rng.random((n_explore, 2, self.n_agents))

    def _grow_tables(self) -> None:
        """What the batched Q-tables' growth would be after this tick (see :meth:`q_table`)."""
        seen, need = self._seen, self._need
        for b in range(2):
            if seen[b, SEEN_ANY]:
                need[b, 0] = max(need[b, 0], seen[b, SEEN_KEY] + 1)
                need[b, 1] = max(need[b, 1], seen[b, SEEN_CAND] + 1)

    def reset(self, agents: np.ndarray | None = None, *, learning: bool = False) -> None:
        """Nothing runs across ticks in the graph world; ``learning`` resets the Q-values too."""
        if learning:
            self._store.reset(slice(None) if agents is None else np.asarray(agents, np.int64))

    # -- the Q-tables, as the batched evaluator shows them ---------------------------------------
    def q_table(self, node_id: str) -> QTable:
        """A q_choice node's :class:`QTable`: the batched evaluator's shape and values (a copy).

        Raises:
            XbtError: No such node, or not a q_choice.
        """
        i = self._indexed.index_of(node_id)
        if i not in self._q_nodes:
            raise XbtError(f"node {node_id} is not a q_choice")
        return self._table(self._q_nodes.index(i))

    @property
    def q_tables(self) -> dict[int, QTable]:
        """Each q_choice's :class:`QTable`, by node index (as ``BatchedEvaluator.q_tables``)."""
        return {i: self._table(b) for b, i in enumerate(self._q_nodes)}

    def _table(self, b: int) -> QTable:
        store = self._store
        table = QTable(self.n_agents, store.initial[b])
        keys, cands = (_pow2_at_least(int(n)) for n in self._need[b])
        table.values = store.dense(b, keys, cands)
        return table
