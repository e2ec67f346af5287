"""The compiled engine in the physics world: the rescue decisions compiled, pymunk for the bodies.

:class:`CompiledPhysicsRescue` ticks a :class:`~edlc.sim.rescue.leaves.RescueSwarm` that lives in
a :class:`~edlc.sim.worlds.physics.world.PhysicsWorld` through the tree of
``edlc/data/xbt/rescue.json``, with the results of the batched evaluator bit for bit (the engine
differential tests compare the arrays tick by tick and whole recordings message by message):

1. the home branch, for the robots at home whose tree is not RUNNING, with the batched leaves
   (``home_visit``, ``drop_off``), as the graph world's
   :class:`~edlc.sim.rescue.compiled.CompiledRescue` does;
2. everything below it for all other robots in one call of the compiled
   :func:`~edlc.sim.rescue.physics_kernels.physics_rescue_tick`: the pick-up, the targets, the
   ``move`` external choice over the candidate edges, the loop guard, exploration, the world's
   ``go`` (resume, arrival, failure, timeout), and the XBT memory of the RUNNING moves;
3. the drives the kernel started, laid out by the world
   (:meth:`~edlc.sim.worlds.physics.world.PhysicsWorld.start_drives`).

The bodies stay pymunk's: the run loop calls ``world.after_tick`` after the tick, as for the
other engines.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from edlc._jit import JIT, announce_compile
from edlc.codes import RewardKind
from edlc.sim.rescue.physics_kernels import IDLE, max_events_per_robot, physics_rescue_tick
from edlc.sim.rescue.structs import events_for, kernel_args, scratch_for
from edlc.xbt.errors import XbtError

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.sim.graph import NavGraph
    from edlc.sim.rescue.leaves import RescueSwarm
    from edlc.sim.worlds.physics.world import PhysicsWorld

__all__ = ["CompiledPhysicsRescue"]

_MOVE, _FAILURE = int(RewardKind.MOVE), int(RewardKind.FAILURE)


class CompiledPhysicsRescue:
    """The rescue tree of a physics-world swarm as a compiled kernel (an ``Engine``).

    Args:
        n_agents: Swarm size.
    """

    mode: ClassVar[str] = "compiled"
    jit: ClassVar[bool] = JIT
    """Whether the kernel is compiled (``False`` under ``EDLC_NO_JIT=1``: plain Python)."""

    def __init__(self, n_agents: int) -> None:
        if n_agents < 1:
            raise XbtError(f"n_agents must be >= 1, got {n_agents}")
        announce_compile(physics_rescue_tick, "the compiled engine's physics tick kernel")
        self.n_agents = n = n_agents
        self._done = np.zeros(n, bool)  # the robots whose tree SUCCEEDED at home this tick
        self._status = np.zeros(n, np.int8)
        self._reward = np.zeros(n, np.float64)
        self._graph: NavGraph | None = None
        self._per_robot = 0
        self._events = events_for(0)
        self._scratch = scratch_for(n, 0, status=self._status, done=self._done)
        self._buffers = (tuple(self._events), tuple(self._scratch))  # as the kernel takes them
        self._branch = np.full(n, IDLE, np.int8)  # the root choice's RUNNING branch
        self._lists = np.zeros((n, 1), np.int64)  # the RUNNING move's candidates ...
        self._count = np.zeros(n, np.int64)  # ... how many ...
        self._pos = np.zeros(n, np.int64)  # ... and which one is RUNNING
        self._starts = (np.zeros(n, np.int64), np.zeros(n, np.int32), np.zeros(n, np.int32))
        self._counts = np.zeros(2, np.int64)

    def _fit(self, graph: NavGraph) -> None:
        """Size the candidate lists (kept across damage) and the event buffers for the graph."""
        self._graph = graph
        degree = int(graph.out_degree().max()) if graph.n_nodes else 0
        width = max(self._lists.shape[1], degree + 1)
        if width > self._lists.shape[1]:
            grown = np.zeros((self.n_agents, width), np.int64)
            grown[:, : self._lists.shape[1]] = self._lists
            self._lists = grown
        self._per_robot = max_events_per_robot(width)
        self._events = events_for(self.n_agents * self._per_robot)
        self._scratch = scratch_for(self.n_agents, width, status=self._status, done=self._done)
        self._buffers = (tuple(self._events), tuple(self._scratch))  # as the kernel takes them

    @property
    def running(self) -> np.ndarray:
        """Whether each robot's tree is RUNNING (a move under way)."""
        return self._branch != IDLE

    def tick(self, ctx: RescueSwarm, agents: np.ndarray | None = None) -> tuple[np.ndarray, Any]:
        """Tick every robot once: ``(status int8[N], reward float64[N])`` (arrays reused)."""
        if agents is not None:
            raise XbtError("the compiled engine ticks the whole swarm (agents=None)")
        world: PhysicsWorld = ctx.world  # type: ignore[assignment]
        if world.graph is not self._graph:
            self._fit(world.graph)
        self._home_branch(ctx)
        self._grow_samples(ctx)
        n_events, n_starts = self._decide(ctx, world)
        if n_starts:
            robots, src, dst = (a[:n_starts] for a in self._starts)
            world.start_drives(robots, src, dst, int(ctx.tick))
        if n_events:
            ev_robot, ev_kind, ev_value = (a[:n_events].copy() for a in self._events)
            ctx.events.extend(ev_robot, ev_kind, ev_value)
            world.moves += int(np.count_nonzero(ev_kind == _MOVE))
            world.failures += int(np.count_nonzero(ev_kind == _FAILURE))
        self._reward[...] = ctx.arrays.reward
        return self._status, self._reward

    def _home_branch(self, ctx: RescueSwarm) -> None:
        """``when at_home``: the visit of the idle robots at home; those delivering are done."""
        arrays, done = ctx.arrays, self._done
        done.fill(False)
        home = ((arrays.node == ctx.world.graph.home) & (self._branch == IDLE)).nonzero()[0]
        if home.size:
            ctx.home_visit(home)
            delivering = home[arrays.carrying[home]]
            if delivering.size:
                ctx.drop_off(delivering)
                done[delivering] = True
        self._status.fill(1)  # SUCCEEDED: the robots done at home; the kernel writes the others

    def _grow_samples(self, ctx: RescueSwarm) -> None:
        """Make room in the sample buffer for the most samples one tick can add."""
        samples = ctx.samples
        needed = int(np.maximum.reduce(samples.count)) + self._per_robot
        if needed > samples.capacity:
            samples.grow(needed)

    def _decide(self, ctx: RescueSwarm, world: PhysicsWorld) -> tuple[int, int]:
        """One call of the kernel: ``(events written, drives to start)``."""
        counts = self._counts
        counts.fill(0)
        params = world.params
        drives = (  # Drives, in its fields' order
            world.active, world.arrived, world.blocked, world.src, world.dst, world.start_tick,
            world.last_tick, world.steps, int(params.timeout_ticks), float(params.step_distance),
            self._branch, self._lists, self._count, self._pos, *self._starts, counts,
        )  # fmt: skip
        physics_rescue_tick(
            *kernel_args(ctx),
            *self._buffers,
            drives,
        )
        return int(counts[0]), int(counts[1])

    def reset(self, agents: np.ndarray | None = None, *, learning: bool = False) -> None:
        """Forget the RUNNING moves (of ``agents``, default all): their trees are idle again."""
        self._branch[slice(None) if agents is None else agents] = IDLE
