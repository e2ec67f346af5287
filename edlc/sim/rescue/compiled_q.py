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
   :func:`~edlc.sim.rescue.kernels_q.rescue_q_tick`, in robot order.

The Q-values of both q_choice nodes live in one array ``(2, N, keys, candidates)`` big enough for
every key and candidate of the graph. :meth:`CompiledRescueQ.q_table` shows a node's table as the
batched evaluator's :class:`~edlc.xbt.batched.base.QTable` of the same shape (the power of two it
would have grown to by now) and the same values: a live view.
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from typing import TYPE_CHECKING, Any, ClassVar, cast

import numpy as np

from edlc._jit import JIT, announce_compile
from edlc.sim.rescue.kernels import max_events_per_robot
from edlc.sim.rescue.kernels_q import SEEN_ANY, SEEN_CAND, SEEN_KEY, rescue_q_tick
from edlc.xbt._tree import index_tree
from edlc.xbt.batched.base import QTable
from edlc.xbt.errors import XbtError
from edlc.xbt.io import loads
from edlc.xbt.nodes import QChoice

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.sim.graph import NavGraph
    from edlc.sim.rescue.home import Home
    from edlc.sim.rescue.leaves import RescueSwarm
    from edlc.xbt.nodes import Node

__all__ = ["CompiledRescueQ", "rescue_q_design"]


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


def _plan_costs(school: Home) -> np.ndarray:
    """``(P, K, n)`` the plan book's costs to each target (what ``cost_to_target`` reads)."""
    costs = getattr(school, "plan_costs", None)
    if costs is not None:
        return cast(np.ndarray, costs())
    return cast(np.ndarray, cast(Any, school).book.costs)  # the School's plan book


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
        self._initial = [float(n.initial) for n in nodes]
        self._slot = np.array([indexed.explore_slot.get(i, -1) for i in q_nodes], np.int64)
        self._epsilon = np.array([n.epsilon for n in nodes], np.float64)
        self._alpha = np.array([n.alpha for n in nodes], np.float64)
        self._need = np.ones((2, 2), np.int64)  # per node: keys, candidates its table must hold
        self._seen = np.zeros((2, 3), np.int64)
        self._q = self._fresh_q(1, 1)
        self._no_draws = np.zeros((1, 2, 1))
        self._done = np.zeros(n_agents, bool)
        self._status = np.zeros(n_agents, np.int8)
        self._reward = np.zeros(n_agents, np.float64)
        self._graph: NavGraph | None = None
        self._per_robot = 0
        self._cand = np.zeros(1, np.int64)
        self._values = np.zeros(1, np.float64)
        self._events = (np.zeros(0, np.int32), np.zeros(0, np.int8), np.zeros(0, np.float64))

    # -- sizes ----------------------------------------------------------------------------------
    def _fit(self, graph: NavGraph, n_targets: int) -> None:
        """Size the scratch and event buffers and the Q-values for this graph."""
        self._graph = graph
        degree = int(graph.out_degree().max()) if graph.n_nodes else 0
        self._per_robot = max_events_per_robot(degree)
        self._cand = np.zeros(degree + 1, np.int64)
        self._values = np.zeros(degree + 1, np.float64)
        size = self.n_agents * self._per_robot
        self._events = (np.zeros(size, np.int32), np.zeros(size, np.int8), np.zeros(size))
        keys = _pow2_at_least(graph.n_nodes * n_targets)
        cands = _pow2_at_least(graph.n_nodes)
        _, _, old_keys, old_cands = self._q.shape
        if keys > old_keys or cands > old_cands:  # grow, keeping what was learnt
            old = self._q
            keys, cands = max(keys, old_keys), max(cands, old_cands)
            self._q = self._fresh_q(keys, cands)
            self._q[:, :, :old_keys, :old_cands] = old

    def _fresh_q(self, keys: int, cands: int) -> np.ndarray:
        """Q-values ``(2, N, keys, cands)`` at their initial values.

        ``np.zeros`` where the initial value is ``+0.0`` (the bundled design): the pages of keys
        no robot meets are then never touched, so they take no memory.
        """
        q = np.zeros((2, self.n_agents, keys, cands))
        for b, initial in enumerate(self._initial):
            if initial != 0.0 or np.signbit(initial):
                q[b] = initial
        return q

    def _reset_q(self, agents: Any) -> None:
        """Set the Q-values of these robots to each node's initial value."""
        for b, initial in enumerate(self._initial):
            self._q[b, agents] = initial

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
        done, status, xbt_reward = self._done, self._status, self._reward
        self._home_branch(ctx, graph.home)
        samples = ctx.samples
        needed = int(samples.count.max()) + self._per_robot
        if needed > samples.capacity:
            samples.grow(needed)
        xu = self._draws(ctx)
        seen = self._seen
        seen[:, SEEN_KEY] = -1
        seen[:, SEEN_CAND] = -1
        seen[:, SEEN_ANY] = 0
        school = ctx.school
        ev_robot, ev_kind, ev_value = self._events
        n_events = rescue_q_tick(
            done, arrays.node, arrays.target, arrays.carrying, arrays.teacher, arrays.plan,
            arrays.activity, arrays.reward, arrays.delivered, arrays.damage, arrays.recent,
            ctx.random.u, world.site_mask, world.targets, graph.indptr, graph.indices,
            graph.cost, school.plan_tables(), _plan_costs(school), school.epsilons(),
            ctx.locate_p, ctx.pickup_reward, ctx.retarget_p, ctx.failure_penalty, ctx.explore,
            ctx.random_fallback, ctx.loop_guard, ctx.tick, self._q, xu, self._slot,
            self._epsilon, self._alpha, seen, samples.count, samples.tick, samples.src,
            samples.dst, samples.cost, samples.failed, samples.teacher, ev_robot, ev_kind,
            ev_value, status, xbt_reward, self._cand, self._values,
        )  # fmt: skip
        if n_events:
            ctx.events.extend(
                ev_robot[:n_events].copy(), ev_kind[:n_events].copy(), ev_value[:n_events].copy()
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
        at_home = np.flatnonzero(arrays.node == home)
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
            self._reset_q(slice(None) if agents is None else np.asarray(agents, np.int64))

    # -- the Q-tables, as the batched evaluator shows them ---------------------------------------
    def q_table(self, node_id: str) -> QTable:
        """The :class:`QTable` of a q_choice node (live): the batched evaluator's shape and values.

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
        table = QTable(self.n_agents, self._initial[b])
        keys, cands = (_pow2_at_least(int(n)) for n in self._need[b])
        table.values = self._q[b, :, :keys, :cands]
        return table
