"""The physics world of one swarm: robots drive the graph's corridors as pymunk bodies.

:class:`PhysicsTerrain` is the shared part (the :class:`~edlc.sim.worlds.graph.GraphWorld` with
the true graph, which damage replaces, and the
:class:`~edlc.sim.worlds.physics.params.PhysicsParams`);
:meth:`PhysicsTerrain.for_swarm` makes one :class:`PhysicsWorld` per swarm, with its own space.

A move ``go(v)`` (the ``go`` leaf, see :meth:`PhysicsWorld.go`):

* starts a *drive* along the corridor ``node -> v`` if that edge exists (else FAILED now, like the
  graph world) and returns RUNNING; the XBT resumes the RUNNING candidate on later ticks, so
  ``go(v)`` is called again each tick while the robot drives;
* returns SUCCEEDED once the robot's body came within ``arrival_radius`` of ``v`` (only then does
  ``arrays.node`` change), with reward ``-cost`` and a move sample of that cost for the teacher;
* returns FAILED if the edge is gone (damage) or the drive took ``timeout_ticks`` ticks: a failure
  sample (``failure_penalty``) goes to the teacher and the robot is not charged.

Move cost = ``speed x`` (ticks spent driving, counted in physics steps): the distance a free robot
covers in that time. On a free corridor it is close to the edge's length (the graph world's
Euclidean cost) less the arrival radius; queues, detours and contacts make it larger.

Between ticks, :meth:`PhysicsWorld.after_tick` runs ``substeps`` physics steps; before each, every
driving robot's velocity is set (in bulk) toward a point ``2 * corridor_width`` ahead on its
keep-right lane (pure pursuit); a robot pushed out of its corridor first steers straight back in
(so a corridor holds two robots abreast and crowds queue); every other robot's velocity is set to
zero (parked robots can be pushed). Damage (:meth:`PhysicsWorld.graph_changed`) blocks the drives
along destroyed edges: they stop at once and their ``go`` fails at its next call.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from edlc.codes import RewardKind
from edlc.portable_math import atan2_array, cabs, cmul
from edlc.sim.rescue.arrays import RECENT
from edlc.sim.worlds.graph import GraphWorld
from edlc.sim.worlds.physics.params import PhysicsParams
from edlc.sim.worlds.physics.space import BodySpace, sunflower
from edlc.xbt.nodes import Status

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.sim.rescue.leaves import RescueSwarm
    from edlc.sim.scenario.model import Scenario

__all__ = ["PhysicsTerrain", "PhysicsWorld"]

_OK, _FAIL, _RUN = np.int8(Status.SUCCEEDED), np.int8(Status.FAILED), np.int8(Status.RUNNING)


class PhysicsTerrain:
    """The physics world of a run: the true graph (shared) and the physics settings.

    Args:
        graph_world: The run's graph world (its ``graph`` is replaced by damage).
        scenario: The scenario (its ``physics`` table and ``size``).

    Raises:
        ScenarioError: If ``scenario.physics`` is invalid.
    """

    kind = "physics"

    def __init__(self, graph_world: GraphWorld, scenario: Scenario) -> None:
        self.graph_world = graph_world
        self.params = PhysicsParams.from_scenario(scenario)
        margin = self.params.corridor_width
        coords = graph_world.graph.coords
        lo = min(0.0, float(coords.min())) if coords.size else 0.0
        hi = max(float(scenario.size), float(coords.max())) if coords.size else float(scenario.size)
        self.bounds = (lo - margin, hi + margin)
        """The walls enclose ``[bounds[0], bounds[1]]^2``; robots never leave it."""

    def for_swarm(self, n_robots: int, seed: np.random.SeedSequence | None = None) -> PhysicsWorld:
        """A fresh physics world for one swarm of ``n_robots`` (all at home).

        The physics has no randomness of its own (``seed`` is accepted for the world interface).
        """
        return PhysicsWorld(self, n_robots)


class PhysicsWorld:
    """One swarm's pymunk world (a :class:`~edlc.sim.worlds.base.World`).

    Args:
        terrain: The shared terrain.
        n_robots: Swarm size.
    """

    kind = "physics"

    def __init__(self, terrain: PhysicsTerrain, n_robots: int) -> None:
        p = terrain.params
        self.terrain = terrain
        self.params = p
        self.n = int(n_robots)
        g = terrain.graph_world.graph
        lo, hi = terrain.bounds
        home = g.coords[g.home].astype(np.float64)
        start = sunflower(
            self.n, home, 2.4 * p.robot_radius, lo + p.robot_radius * 1.5, hi - p.robot_radius * 1.5
        )
        self.bodies = BodySpace(
            start, p.robot_radius, terrain.bounds, collisions=p.collisions, iterations=p.iterations
        )
        self.pos = start[:, 0] + 1j * start[:, 1]  # complex x + iy
        self.heading = np.zeros(self.n)
        n = self.n
        # driving state, one entry per robot
        self.active = np.zeros(n, bool)  # a drive exists (RUNNING or finished, not yet reported)
        self.arrived = np.zeros(n, bool)  # reached dst (reported at the next go call)
        self.blocked = np.zeros(n, bool)  # its edge disappeared while driving
        self.src = np.full(n, -1, np.int32)
        self.dst = np.full(n, -1, np.int32)
        self.start_tick = np.zeros(n, np.int64)
        self.last_tick = np.full(n, -2, np.int64)  # last tick go() was called for the drive
        self.steps = np.zeros(n, np.int64)  # physics steps spent driving
        self._lane = np.zeros(n, complex)  # lane start (complex), direction (unit), length, dst
        self._dir = np.zeros(n, complex)
        self._len = np.zeros(n)
        self._goal = np.zeros(n, complex)
        self._edges: tuple[Any, frozenset[int]] | None = None
        self.moves = 0  # moves reported as completed, and as failed (statistics)
        self.failures = 0

    # -- the world interface -------------------------------------------------------------------
    @property
    def graph(self) -> Any:
        """The true navigation graph (the terrain's, replaced by damage)."""
        return self.terrain.graph_world.graph

    @property
    def targets(self) -> np.ndarray:
        """Home first, then the victim sites."""
        return self.terrain.graph_world.targets

    @property
    def site_mask(self) -> np.ndarray:
        """Whether each node is a victim site."""
        return self.terrain.graph_world.site_mask

    def go_leaves(self) -> tuple[Callable[..., Any], Callable[..., Any]]:
        """The ``(batched, reference)`` forms of this world's ``go`` action."""

        def go(ctx: Any, agents: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return self.go(ctx, agents, dst)

        def go_reference(state: Any, dst: int) -> float | Status:
            return self.go_one(state.swarm, state.i, int(dst))

        go.__doc__ = go_reference.__doc__ = "Drive the corridor node -> dst (RUNNING until there)."
        return go, go_reference

    def graph_changed(self) -> None:
        """Damage replaced the graph: drives along edges that no longer exist are blocked.

        That includes a robot that reached the end of its edge but whose ``go`` has not reported
        the move yet: a move counts when ``go`` reports it, on the graph of that moment.
        """
        live = np.flatnonzero(self.active)
        if live.size:
            gone = self.graph.edge_index(self.src[live], self.dst[live]) < 0
            self.blocked[live[gone]] = True
            self.arrived[live[gone]] = False

    def positions(self, swarm: object = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, y, heading)`` of the robots' bodies (heading: direction of the last motion)."""
        return self.pos.real.copy(), self.pos.imag.copy(), self.heading.copy()

    def place(self, swarm: Any, nodes: np.ndarray) -> None:
        """Put the robots on ``nodes`` (one per robot): each node's robots in a small spiral.

        For setting up tests and benchmarks; drives are cancelled. Updates ``swarm.arrays.node``.
        """
        nodes = np.asarray(nodes, np.int32)
        p = self.params
        lo, hi = self.terrain.bounds
        xy = self.graph.coords.astype(np.float64)
        z = np.empty(self.n, complex)
        for v in np.unique(nodes).tolist():
            mine = np.flatnonzero(nodes == v)
            pts = sunflower(
                mine.size,
                xy[v],
                2.4 * p.robot_radius,
                lo + 1.5 * p.robot_radius,
                hi - 1.5 * p.robot_radius,
            )
            z[mine] = pts[:, 0] + 1j * pts[:, 1]
        self.bodies.teleport(z)
        self.pos = z
        self.active[:] = False
        swarm.arrays.node[:] = nodes

    # -- the go action ---------------------------------------------------------------------------
    def go(
        self, ctx: RescueSwarm, agents: np.ndarray, dst: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The batched ``go`` leaf for ``agents`` with candidate next nodes ``dst``.

        Returns per agent the status (RUNNING while driving, SUCCEEDED on arrival, FAILED for a
        missing or blocked edge or a timeout) and the reward (``-cost`` on arrival, else 0).
        A virtual context (plan ranking) gets the graph world's one-tick estimate instead.
        """
        if getattr(ctx, "is_virtual", False):
            return ctx.go(agents, dst)
        agents = np.asarray(agents, np.int64)
        dst = np.asarray(dst, np.int32)
        tick = int(ctx.tick)
        p = self.params
        src = ctx.arrays.node[agents]
        exists = self.graph.edge_index(src, dst) >= 0
        resume = (
            self.active[agents]
            & (self.dst[agents] == dst)
            & (self.src[agents] == src)
            & (self.last_tick[agents] >= tick - 1)
        )
        arrived = resume & self.arrived[agents]
        timed_out = (tick - self.start_tick[agents]) >= p.timeout_ticks
        failed = ~arrived & (~exists | (resume & (self.blocked[agents] | timed_out)))
        fresh = exists & ~resume
        running = ~arrived & ~failed
        self.start_drives(agents[fresh], src[fresh], dst[fresh], tick)
        self.last_tick[agents[running]] = tick
        done = ~running
        self.active[agents[done]] = False
        status = np.where(arrived, _OK, np.where(failed, _FAIL, _RUN)).astype(np.int8)
        cost = np.where(arrived, self.steps[agents] * p.step_distance, 0.0)
        if done.any():
            won = agents[arrived]
            ctx.arrays.recent[won, ctx.tick % RECENT] = src[arrived]
            ctx.arrays.node[won] = dst[arrived]
            ctx.arrays.damage[won] += cost[arrived]
            ctx.reward(won, RewardKind.MOVE, -cost[arrived])
            ctx.events.add(agents[failed], RewardKind.FAILURE, 0.0)
            penalty = np.where(arrived, cost, ctx.failure_penalty)
            ctx.samples.append(
                agents[done],
                tick,
                src[done],
                dst[done],
                penalty[done],
                failed[done],
                ctx.deciding_teacher(agents[done]),
            )
            self.moves += int(arrived.sum())
            self.failures += int(failed.sum())
        return status, -cost

    def go_one(self, ctx: RescueSwarm, i: int, dst: int) -> float | Status:
        """The reference ``go`` for robot ``i``: plain Python, the same results as :meth:`go`.

        Returns the move's reward (``-cost``) on arrival, else ``Status.RUNNING`` or
        ``Status.FAILED``.
        """
        if getattr(ctx, "is_virtual", False):
            status, reward = ctx.go(np.array([i]), np.array([dst]))
            return float(reward[0]) if status[0] == _OK else Status(int(status[0]))
        tick = int(ctx.tick)
        src = int(ctx.arrays.node[i])
        resume = (
            bool(self.active[i])
            and int(self.dst[i]) == dst
            and int(self.src[i]) == src
            and int(self.last_tick[i]) >= tick - 1
        )
        arrived = resume and bool(self.arrived[i])
        if not arrived:
            if not self._has_edge(src, dst) or (
                resume
                and (
                    bool(self.blocked[i])
                    or tick - int(self.start_tick[i]) >= self.params.timeout_ticks
                )
            ):
                self.active[i] = False
                one = np.array([i])
                ctx.events.add(one, RewardKind.FAILURE, 0.0)
                ctx.samples.append(
                    one,
                    tick,
                    np.array([src]),
                    np.array([dst]),
                    np.array([ctx.failure_penalty]),
                    True,
                    ctx.deciding_teacher(one),
                )
                self.failures += 1
                return Status.FAILED
            if not resume:
                self.start_drives(np.array([i]), np.array([src]), np.array([dst]), tick)
            self.last_tick[i] = tick
            return Status.RUNNING
        self.active[i] = False
        cost = int(self.steps[i]) * self.params.step_distance
        one = np.array([i])
        ctx.arrays.recent[i, ctx.tick % RECENT] = src
        ctx.arrays.node[i] = dst
        ctx.arrays.damage[i] += cost
        ctx.reward(one, RewardKind.MOVE, -cost)
        ctx.samples.append(
            one,
            tick,
            np.array([src]),
            np.array([dst]),
            np.array([cost]),
            False,
            ctx.deciding_teacher(one),
        )
        self.moves += 1
        return -cost

    def _has_edge(self, u: int, v: int) -> bool:
        graph = self.graph
        if self._edges is None or self._edges[0] is not graph:
            self._edges = (graph, frozenset(graph.keys.tolist()))
        return u * graph.n_nodes + v in self._edges[1]

    def start_drives(self, robots: np.ndarray, src: np.ndarray, dst: np.ndarray, tick: int) -> None:
        """Start the drives ``src -> dst`` of ``robots`` (each at most once) at ``tick``.

        The part of ``go`` that lays out the corridor's lane (the compiled engine calls it after
        its kernel for the drives the kernel started).
        """
        if not robots.size:
            return
        xy = self.graph.coords
        a = xy[src, 0] + 1j * xy[src, 1]
        b = xy[dst, 0] + 1j * xy[dst, 1]
        length = cabs(b - a)
        u = np.divide(b - a, length, out=np.zeros_like(a), where=length > 0)  # complex/real: exact
        # keep right: -i u, the direction turned clockwise (written out: no complex product)
        right = (u.imag - 1j * u.real) * self.params.lane_offset
        self._lane[robots] = a + right
        self._dir[robots] = u
        self._len[robots] = length
        self._goal[robots] = b
        self.active[robots] = True
        self.arrived[robots] = False
        self.blocked[robots] = False
        self.src[robots], self.dst[robots] = src, dst
        self.start_tick[robots] = tick
        self.steps[robots] = 0

    # -- physics ---------------------------------------------------------------------------------
    def after_tick(self, swarm: Any) -> None:
        """Run ``substeps`` physics steps: drivers steer along their lanes, the others stop."""
        tick = int(swarm.tick)
        p = self.params
        abandoned = self.active & ~self.arrived & (self.last_tick != tick)
        self.active[abandoned] = False  # the XBT stopped calling go: the drive is over
        m = np.flatnonzero(self.active & ~self.arrived & ~self.blocked)
        bodies = self.bodies
        bodies.stop_all()
        lane, u, length, goal = self._lane[m], self._dir[m], self._len[m], self._goal[m]
        back = np.conj(u)
        vmax, dt, look, reach = p.velocity, p.dt, 2.0 * p.corridor_width, p.arrival
        # a centre more than half a radius beyond |corridor_width / 2 - radius| of the centre line
        # is outside the corridor: it must get back in before it may advance (queues form)
        off, band = p.lane_offset, p.corridor_width / 2 - p.robot_radius / 2
        z = self.pos
        for k in range(p.substeps):
            if m.size:  # pure pursuit: aim `look` ahead of the projection on the lane ...
                q = z[m]
                w = cmul(q - lane, back)  # (along the lane, off the lane to the left)
                s = w.real
                out = np.abs(w.imag - off) > band  # (the lane is `off` right of the centre)
                out &= s >= 0.0
                out &= s <= length
                s += np.where(out, 0.0, look)  # ... or, outside the corridor, straight back in
                np.minimum(np.maximum(s, 0.0, out=s), length, out=s)  # (ufuncs: np.clip is slow)
                aim = lane + u * s
                aim -= q
                dist = cabs(aim)
                np.maximum(dist, 1e-12, out=dist)
                scale = np.divide(vmax, dist, out=dist)
                np.minimum(scale, 1.0 / dt, out=scale)
                aim *= scale
                bodies.stage(m, aim)
            bodies.step(dt)
            z = bodies.positions()
            if m.size:
                there = cabs(z[m] - goal) <= reach
                if there.any():
                    done = m[there]
                    self.arrived[done] = True
                    self.steps[done] += k + 1
                    bodies.stage(done, 0.0)
                    keep = ~there
                    m, lane, u, back = m[keep], lane[keep], u[keep], back[keep]
                    length, goal = length[keep], goal[keep]
        self.steps[m] += p.substeps
        self.pos = z
        v = bodies.velocities()
        turning = cabs(v) > 1e-9
        self.heading[turning] = atan2_array(v[turning].imag, v[turning].real)
