"""The rescue robots' batched leaves: the XBT of ``edlc/data/xbt/rescue.json`` over the arrays.

:class:`RescueSwarm` is the batched context of one swarm: it holds the robots' arrays
(:class:`~edlc.sim.rescue.arrays.SwarmArrays`), the per-tick random draws, the students' sample
buffers and the per-tick event buffers, and it is what every leaf receives. Each leaf exists in two
forms with identical results: the **batched** form here (numpy over the index array of the agents
that reach it; the fast path) and the **reference** form (:mod:`~edlc.sim.rescue.reference`: plain
Python for one robot, ``ctx.agent(i)``; the readable specification, used by the reference
interpreter and the differential tests). :func:`~edlc.sim.rescue.registry.leaf_registry` registers
both.

Robot rules (design §5; the original code, see ``docs/original-experiment.md``):

* ``at_home``/``carrying``: tests. ``victim_located``: at a victim site with probability
  ``locate_p`` per tick (drawn even when carrying). ``pick_up`` fails when carrying, else +10.
* ``drop_off``: +10000 at home. ``home_visit``: hand in samples, take a plan (see
  :class:`~edlc.sim.rescue.home.Home`, implemented by :class:`~edlc.teachers.school.School`).
* ``target_home``; ``target_victim`` re-picks a uniformly random victim site when the robot has no
  victim-site target, and otherwise with probability ``retarget_p``.
* ``candidate_edges`` (the ``move`` external choice): the plan's next hop toward the target first,
  then the other real out-edges in table order; with the plan's epsilon the first real candidate
  is swapped with a uniformly random real one, itself included (exploration, as the original's
  ``epsilon_greedy_child_fun``). ``go(v)`` crosses edge ``node -> v`` if
  it exists (reward ``-cost``; a move sample), else fails: a failure sample (``failure_penalty``)
  goes to the teacher, the robot is not charged, and the next candidate is tried. With
  ``fallback = "random"`` (the default) that is a uniformly random real edge; with ``"first"`` it
  is the first real edge in table order, as in the original, which can trap a robot that does not
  explore in a cycle between the missing hop and that fallback. One edge per tick.
* Loop guard (``loop_guard``, on by default; the original has none): a hop back into the nodes the
  robot left since its target last changed (except on a round trip at the target) is a loop no
  consistent table makes - a mutation from the noisy channel, or a stale table after damage - so
  the robot distrusts it and takes a random real edge.

Moving is the world's job: the graph world crosses an edge in one tick; the physics world
(:mod:`edlc.sim.worlds.physics`) registers its own ``go`` that stays RUNNING while the body drives.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from edlc.codes import Activity, RewardKind
from edlc.sim.rescue.arrays import (
    RECENT,
    SampleBuffer,
    SwarmArrays,
    TickEvents,
    TickRandom,
    group_of,
)
from edlc.sim.rescue.reference import RobotView
from edlc.xbt.nodes import Status

FALLBACKS = ("random", "first")
"""What a robot does after a planned hop that is not a real edge (``students.fallback``)."""

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.sim.rescue.home import Home
    from edlc.sim.worlds.base import World

__all__ = ["FALLBACKS", "Batch", "GoBatched", "RescueSwarm", "shaped_go"]

Batch = tuple[np.ndarray, np.ndarray]
"""What a batched action returns: ``(status: int8[k], reward: float64[k])``."""

GoBatched = Callable[["RescueSwarm", np.ndarray, np.ndarray], Batch]
"""A batched ``go`` action: ``go(ctx, agents, dst) -> (status, reward)``."""

_OK = np.int8(Status.SUCCEEDED)
_FAIL = np.int8(Status.FAILED)


class RescueSwarm:
    """The batched context of one rescue swarm (and, through :meth:`agent`, its per-agent states).

    Args:
        world: The world the swarm lives in (:class:`~edlc.sim.worlds.base.World`: ``graph``,
            the true :class:`~edlc.sim.graph.NavGraph`; ``targets``, home first, then victim
            sites; ``site_mask``, bool per node).
        n_robots: Swarm size.
        school: The teachers at home (:class:`~edlc.sim.rescue.home.Home`, e.g.
            :class:`~edlc.teachers.school.School`).
        rng: Source of the per-tick draws.
        locate_p: Probability per tick of locating a victim at a site.
        pickup_reward: Reward of a pick-up.
        dropoff_reward: Reward of a drop-off at home.
        retarget_p: Probability per tick of picking a new victim site.
        failure_penalty: Cost of a failure sample (reported to the teacher, not charged).
        explore: Deliberate exploration with the teacher's epsilon (off: only channel noise
            varies the plans).
        fallback: After a planned hop that is not a real edge: ``"random"`` takes a uniformly
            random real edge, ``"first"`` the first real edge in table order (the original).
        loop_guard: Distrust a planned hop back into the robot's recent nodes (off: the
            original, which follows every entry).
    """

    def __init__(
        self,
        world: World,
        n_robots: int,
        school: Home,
        rng: np.random.Generator,
        *,
        locate_p: float = 0.3,
        pickup_reward: float = 10.0,
        dropoff_reward: float = 10000.0,
        retarget_p: float = 0.1,
        failure_penalty: float = 100.0,
        explore: bool = True,
        fallback: str = "random",
        loop_guard: bool = True,
    ) -> None:
        if fallback not in FALLBACKS:
            raise ValueError(f"fallback must be one of {', '.join(FALLBACKS)}, not {fallback!r}")
        self.world = world
        self.school = school
        self.arrays = SwarmArrays.create(n_robots, int(world.graph.home))
        self.random = TickRandom(rng, n_robots)
        self.samples = SampleBuffer(n_robots)
        self.events = TickEvents()
        self.locate_p = float(locate_p)
        self.pickup_reward = float(pickup_reward)
        self.dropoff_reward = float(dropoff_reward)
        self.retarget_p = float(retarget_p)
        self.failure_penalty = float(failure_penalty)
        self.explore = bool(explore)
        self.random_fallback = fallback == "random"
        self.loop_guard = bool(loop_guard)
        self.tick = 0
        self.is_virtual = False

    @property
    def n_robots(self) -> int:
        """Number of robots."""
        return len(self.arrays)

    def begin_tick(self, tick: int) -> None:
        """Start a tick: draw the random numbers, clear the per-tick buffers."""
        self.tick = tick
        self.random.draw()
        self.arrays.reward.fill(0.0)
        self.events.clear()
        self.school.begin_tick(tick)

    # -- the batched-context protocol ----------------------------------------------------------
    def agent(self, i: int) -> RobotView:
        """The per-agent state of robot ``i`` (its writes go to these arrays)."""
        return RobotView(self, int(i))

    def virtual(self) -> RescueSwarm:
        """A copy whose moves are simulated on copies of the arrays.

        Nothing is recorded, nothing reaches the teachers or the real robots.
        """
        twin = copy.copy(self)
        twin.arrays = SwarmArrays(**{k: v.copy() for k, v in vars(self.arrays).items()})
        twin.samples = SampleBuffer(self.n_robots)
        twin.events = TickEvents()
        twin.is_virtual = True
        return twin

    # -- helpers (public: a world's own ``go`` uses them) ------------------------------------------
    def reward(self, agents: np.ndarray, kind: RewardKind, values: np.ndarray | float) -> None:
        """Give ``agents`` a reward of ``kind`` this tick (their tick reward and a reward event)."""
        self.arrays.reward[agents] += values
        self.events.add(agents, kind, values)

    def deciding_teacher(self, agents: np.ndarray) -> np.ndarray:
        """The teacher whose decisions each robot follows toward its current target."""
        return self.arrays.teacher[agents, group_of(self.arrays.target[agents])]

    def _epsilon(self, agents: np.ndarray) -> np.ndarray:
        if not self.explore:
            return np.zeros(agents.size)
        return self.school.epsilon_of(self.deciding_teacher(agents))

    def _next_hop(self, agents: np.ndarray) -> np.ndarray:
        target = self.arrays.target[agents]
        plan = self.arrays.plan[agents, group_of(target)]
        return self.school.next_hop(plan, target, self.arrays.node[agents])

    def _guarded_hop(self, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The plan's next hop, unless it leads back to a node the robot just left (a loop).

        A consistent table never revisits a node on the way to one target (its paths are
        shortest), so a hop into the robot's recent nodes (since its target last changed) is a loop
        in its copy: a mutation from the noisy channel. The robot distrusts the entry (no planned
        hop) and takes a random real edge. Returns ``(hop, loop)``.

        The round trip at a target (a robot waiting for a victim) is no loop: at the target the
        table's hop is the best round-trip neighbour, often the node the robot came from, and the
        way back may pass nodes of the way in. So the guard is off at the target and once the
        robot has left its target (the target is among its recent nodes); else a robot waiting at
        a site would wander off.
        """
        hop = self._next_hop(agents)
        if not self.loop_guard:
            return hop, np.zeros(agents.size, bool)
        recent = self.arrays.recent[agents]
        goal = self.world.targets[np.maximum(self.arrays.target[agents], 0)]
        loop = (recent == hop[:, None]).any(axis=1) & (hop >= 0)
        loop &= (self.arrays.node[agents] != goal) & ~(recent == goal[:, None]).any(axis=1)
        return np.where(loop, -1, hop), loop

    def _set_target(self, agents: np.ndarray, target: np.ndarray | int) -> None:
        """Set targets; a robot whose target changes forgets its recent nodes."""
        changed = agents[self.arrays.target[agents] != target]
        self.arrays.recent[changed] = -1
        self.arrays.target[agents] = target

    # -- batched leaves --------------------------------------------------------------------------
    def at_home(self, agents: np.ndarray) -> np.ndarray:
        """Robots standing on the home node."""
        return self.arrays.node[agents] == self.world.graph.home

    def carrying(self, agents: np.ndarray) -> np.ndarray:
        """Robots carrying a victim."""
        return self.arrays.carrying[agents]

    def victim_located(self, agents: np.ndarray) -> np.ndarray:
        """Robots at a victim site that locate a victim this tick (probability ``locate_p``)."""
        return self.world.site_mask[self.arrays.node[agents]] & (
            self.random.locate[agents] < self.locate_p
        )

    def pick_up(self, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pick up the located victim (+pickup reward); fails when already carrying."""
        free = ~self.arrays.carrying[agents]
        got = agents[free]
        self.arrays.carrying[got] = True
        self.arrays.activity[agents] = Activity.RESCUE
        self.reward(got, RewardKind.PICKUP, self.pickup_reward)
        self.arrays.delivered[got] += self.pickup_reward
        reward = np.where(free, self.pickup_reward, 0.0)
        return np.where(free, _OK, _FAIL), reward

    def drop_off(self, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deliver the carried victim at home (+drop-off reward)."""
        self.arrays.carrying[agents] = False
        self.reward(agents, RewardKind.DROPOFF, self.dropoff_reward)
        self.arrays.delivered[agents] += self.dropoff_reward
        if not self.is_virtual:
            self.school.delivered(agents, self.arrays)
        return np.full(agents.size, _OK), np.full(agents.size, self.dropoff_reward)

    def home_visit(self, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hand in the samples and take a plan from the teachers at home."""
        self.visit_home(agents)
        return np.full(agents.size, _OK), np.zeros(agents.size)

    def visit_home(self, agents: np.ndarray) -> None:
        """What ``home_visit`` does, without its XBT result (the compiled engines call it)."""
        self.arrays.activity[agents] = Activity.HOME
        if not self.is_virtual:
            samples, owner = self.samples.take(agents)
            self.school.visit(agents, samples, owner, self.arrays, self.world.graph)

    def target_home(self, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Head for home (target 0)."""
        self._set_target(agents, 0)
        self.arrays.activity[agents] = Activity.RETURN
        return np.full(agents.size, _OK), np.zeros(agents.size)

    def target_victim(self, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keep the current victim site, or pick a random one (none yet, or with ``retarget_p``)."""
        n_sites = len(self.world.targets) - 1
        repick = (self.arrays.target[agents] < 1) | (self.random.retarget[agents] < self.retarget_p)
        chosen = agents[repick]
        pick = (self.random.retarget_pick[chosen] * n_sites).astype(np.int32)
        self._set_target(chosen, 1 + np.minimum(pick, n_sites - 1))
        self.arrays.activity[agents] = Activity.EXPLORE
        return np.full(agents.size, _OK), np.zeros(agents.size)

    def candidate_edges(self, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per robot: the plan's next hop, then the other real out-neighbours (CSR)."""
        graph = self.world.graph
        k = agents.size
        node = self.arrays.node[agents]
        hop, loop = self._guarded_hop(agents)
        start = graph.indptr[node]
        deg = graph.indptr[node + 1] - start
        total = int(deg.sum())
        owner = np.repeat(np.arange(k), deg)
        first = np.cumsum(deg) - deg
        nbr = graph.indices[np.repeat(start - first, deg) + np.arange(total)]
        keep = nbr != hop[owner]
        owner, nbr = owner[keep], nbr[keep]
        kept = np.bincount(owner, minlength=k)
        has_hop = hop >= 0
        fake = has_hop & (kept == deg)  # the plan's hop is not a real out-edge
        lens = has_hop.astype(np.int64) + kept
        offsets = np.zeros(k + 1, np.int64)
        np.cumsum(lens, out=offsets[1:])
        values = np.empty(int(offsets[-1]), np.int64)
        values[offsets[:-1][has_hop]] = hop[has_hop]
        rank = np.arange(owner.size) - np.searchsorted(owner, owner)
        values[offsets[owner] + has_hop[owner] + rank] = nbr
        # Exploration swaps the first real candidate with a uniformly random real one (possibly
        # itself); a fake hop stays first, so its failure is always reported, as in the original.
        real = lens - fake
        # A loop, or a fake hop (it will fail) with the random fallback, makes the robot pick a
        # random real edge; with the "first" fallback the first real edge in table order follows.
        forced = (loop | fake) if self.random_fallback else loop
        explore = ((self.random.explore[agents] < self._epsilon(agents)) | forced) & (real > 1)
        if explore.any():
            j = np.flatnonzero(explore)
            other = (self.random.explore_pick[agents[j]] * real[j]).astype(np.int64)
            a = offsets[j] + fake[j]
            b = a + np.minimum(other, real[j] - 1)
            values[a], values[b] = values[b], values[a].copy()
        return offsets, values

    def go(self, agents: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cross edge ``node -> dst`` in one tick; fail (failure sample) if it does not exist."""
        graph = self.world.graph
        src = self.arrays.node[agents]
        dst = np.asarray(dst, dtype=np.int32)
        edge = graph.edge_index(src, dst)
        ok = edge >= 0
        cost = np.where(ok, graph.cost[np.maximum(edge, 0)], 0.0)
        moved = agents[ok]
        self.arrays.recent[moved, self.tick % RECENT] = src[ok]
        self.arrays.node[moved] = dst[ok]
        self.arrays.damage[moved] += cost[ok]
        self.reward(moved, RewardKind.MOVE, -cost[ok])
        failed = agents[~ok]
        self.events.add(failed, RewardKind.FAILURE, 0.0)
        penalty = np.where(ok, cost, self.failure_penalty)
        self.samples.append(
            agents, self.tick, src, dst, penalty, ~ok, self.deciding_teacher(agents)
        )
        return np.where(ok, _OK, _FAIL), np.where(ok, -cost, 0.0)  # +0.0 (not -0.0) on failure

    def potential(self, agents: np.ndarray) -> np.ndarray:
        """The plan's cost from each robot's node to its target (0 where unknown)."""
        target = self.arrays.target[agents]
        plan = self.arrays.plan[agents, group_of(target)]
        d = self.school.cost_to_target(plan, target, self.arrays.node[agents])
        return np.where(np.isfinite(d), d, 0.0)

    def go_learn(self, agents: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``go`` for the RL(Q) move node: the same move, the reward shaped for learning.

        The XBT reward is ``-cost + d(node) - d(next)`` with ``d`` the plan's cost to the target
        (potential-based shaping: 0 for a move that keeps the plan's promise, negative for a worse
        one); a failed hop gets ``-failure_penalty``. The robot's real reward (recorded) is the
        move's, as for ``go``.
        """
        return shaped_go(self, agents, dst, RescueSwarm.go)

    def node_target(self, agents: np.ndarray) -> np.ndarray:
        """Q-table key of the RL(Q) move node: ``node * K + target``."""
        k = len(self.world.targets)
        return self.arrays.node[agents].astype(np.int64) * k + np.maximum(
            self.arrays.target[agents], 0
        )


def shaped_go(ctx: RescueSwarm, agents: np.ndarray, dst: np.ndarray, go: GoBatched) -> Batch:
    """Run a batched ``go`` leaf and shape its reward by the plan's potential (``go_learn``).

    Args:
        ctx: The swarm.
        agents: Index array of the robots.
        dst: Their candidate next nodes.
        go: The world's batched ``go`` (:meth:`RescueSwarm.go` in the graph world).
    """
    before = ctx.potential(agents)
    status, reward = go(ctx, agents, dst)
    after = ctx.potential(agents)
    failed = status == _FAIL
    return status, np.where(failed, -ctx.failure_penalty, reward + before - after)
