"""The compiled kernels' state: typed structs of arrays, one per part of the tick.

The kernels (:mod:`~edlc.sim.rescue.kernels`, :mod:`~edlc.sim.rescue.physics_kernels`) take a
handful of these instead of dozens of positional arrays. Each is a :class:`typing.NamedTuple`:
numba compiles attribute access on it to a field load (no lookup at run time), and mypy sees the
field types. They hold views of the engines' arrays (nothing is copied): a kernel writes the
swarm's arrays in place through :class:`Robots`.

The engines pass them as plain tuples of their fields (:data:`Plain`), built by
:func:`kernel_args` from the objects that own the arrays (the swarm's
:class:`~edlc.sim.rescue.arrays.SwarmArrays`, the :class:`~edlc.sim.rescue.arrays.SampleBuffer`,
the world, the school); the kernels' entry points rebuild the named structs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.sim.rescue.leaves import RescueSwarm

__all__ = [
    "Blocks",
    "Drives",
    "Events",
    "Plans",
    "QLearner",
    "Robots",
    "Rules",
    "SampleLog",
    "Scratch",
    "Tick",
    "WorldGraph",
    "events_for",
    "kernel_args",
    "scratch_for",
]

Array = np.ndarray[Any, Any]


class Robots(NamedTuple):
    """The swarm's state, one entry per robot (:class:`~edlc.sim.rescue.arrays.SwarmArrays`)."""

    node: Array
    target: Array
    carrying: Array
    teacher: Array
    plan: Array
    activity: Array
    reward: Array
    delivered: Array
    damage: Array
    recent: Array


class Tick(NamedTuple):
    """The tick: its number and its draws, ``u`` ``(5, N)`` in the rows of ``TickRandom``."""

    tick: int
    u: Array


class WorldGraph(NamedTuple):
    """What the robots' rules read of the world: home, the victim sites, the true graph (CSR)."""

    home: int
    site_mask: Array
    targets: Array
    """Target nodes, home first."""
    indptr: Array
    indices: Array
    cost: Array


class Plans(NamedTuple):
    """The plan book as the students read it, and each teacher's current exploration rate."""

    tables: Array
    """``(P, K, n)`` next hops toward each target."""
    costs: Array
    """``(P, K, n)`` costs to each target (the potentials of ``go_learn``)."""
    live_epsilon: Array
    """Each teacher's exploration rate now (last entry: no teacher)."""


class Rules(NamedTuple):
    """The swarm's rules and the students' options."""

    locate_p: float
    pickup_reward: float
    dropoff_reward: float
    retarget_p: float
    failure_penalty: float
    explore: bool
    random_fallback: bool
    loop_guard: bool


class SampleLog(NamedTuple):
    """The students' move samples until they hand them in (:class:`SampleBuffer`)."""

    filled: Array
    """How many samples each robot holds."""
    tick: Array
    src: Array
    dst: Array
    cost: Array
    failed: Array
    teacher: Array


class Events(NamedTuple):
    """The tick's reward events, in robot order (the caller sizes them)."""

    robot: Array
    kind: Array
    value: Array


class Scratch(NamedTuple):
    """An engine's per-tick buffers: outputs and scratch rows (unused ones may be empty)."""

    status: Array
    """Output: each robot's tree status."""
    done: Array
    """Input: the robots whose tree already SUCCEEDED at home this tick (left alone)."""
    xbt_reward: Array
    """Output: each robot's XBT reward (the RL(Q) engine)."""
    dropped: Array
    """Output: the robots that delivered a victim, in order (the graph engine)."""
    cand: Array
    """Scratch: one robot's candidates, at least ``max_degree + 1`` entries."""
    cand_edge: Array
    """Scratch: each candidate's edge (-1: a planned hop that is not one)."""
    values: Array
    """Scratch: each candidate's Q-value (the RL(Q) engine)."""


class Blocks(NamedTuple):
    """Each block's own counts and scratch rows in a parallel tick.

    (:func:`~edlc.sim.rescue.kernels.rescue_tick_blocks`.)
    """

    counts: Array
    """``(B, 2)`` output: each block's reward events and deliveries."""
    cand: Array
    """``(B, width)`` scratch: each block's candidates (as :attr:`Scratch.cand`)."""
    cand_edge: Array
    """``(B, width)`` scratch: their edges."""


class QLearner(NamedTuple):
    """The two ``q_choice`` nodes of the RL(Q) design (return, explore) and their Q-values."""

    q: Array
    """``(2, N, keys, columns)`` the Q-values, ``q[b, robot, key, slot_of[node, candidate]]``."""
    slot_of: Array
    """``(n, n)`` each candidate's column at its node (-1: none yet)."""
    xu: Array
    """``(n_explore, 2, N)`` the XBT's exploration draws of the tick."""
    q_slot: Array
    """Per node: its row in ``xu`` (-1: it does not explore)."""
    q_epsilon: Array
    q_alpha: Array
    seen: Array
    """Output, ``(2, 3)``: per node the largest key and candidate met, and whether any robot had
    a candidate (``SEEN_*`` of :mod:`~edlc.sim.rescue.kernels`)."""


class Drives(NamedTuple):
    """The physics world's drives and the XBT's memory of the RUNNING moves.

    The first eight are the world's driving arrays
    (:class:`~edlc.sim.worlds.physics.world.PhysicsWorld`); ``branch``, ``lists``, ``listed`` and
    ``pos`` the root choice's RUNNING branch and the RUNNING move's candidate list, its length
    and the RUNNING candidate (:mod:`~edlc.sim.rescue.physics_kernels`); ``start_*`` the drives
    the kernel asks the world to start, and ``counts`` ``[n_events, n_starts]``.
    """

    active: Array
    arrived: Array
    blocked: Array
    src: Array
    dst: Array
    start_tick: Array
    last_tick: Array
    steps: Array
    timeout_ticks: int
    step_distance: float
    branch: Array
    lists: Array
    listed: Array
    pos: Array
    start_robot: Array
    start_src: Array
    start_dst: Array
    counts: Array


def events_for(size: int) -> Events:
    """Event buffers for ``size`` reward events."""
    return Events(np.zeros(size, np.int32), np.zeros(size, np.int8), np.zeros(size))


def scratch_for(n: int, width: int, *, status: Array | None = None, **given: Array) -> Scratch:
    """A :class:`Scratch` for ``n`` robots whose candidate lists hold ``width`` entries.

    ``status`` and the other fields may be given (arrays the engine keeps); the rest are new.
    """
    return Scratch(
        status=np.zeros(n, np.int8) if status is None else status,
        done=given.get("done", np.zeros(n, bool)),
        xbt_reward=given.get("xbt_reward", np.zeros(n, np.float64)),
        dropped=given.get("dropped", np.zeros(n, np.int64)),
        cand=np.zeros(width, np.int64),
        cand_edge=np.zeros(width, np.int64),
        values=np.zeros(width, np.float64),
    )


_NO_COSTS = np.zeros((0, 0, 0))
"""``Plans.costs`` for the kernels that do not read the plans' costs (all but RL(Q)'s)."""


Plain = tuple[Any, ...]
"""A struct as the kernels' entry points take it: a plain tuple of its fields, in order. numba's
dispatcher types a plain tuple in C, a NamedTuple through Python's ``typeof`` (about 4 us each);
the entry points rebuild the named structs inside the compiled code."""


def kernel_args(
    ctx: RescueSwarm, *, costs: bool = False
) -> tuple[Plain, Plain, Plain, Plain, Plain, Plain]:
    """The first six arguments of every tick kernel, over a swarm as it is now (plain tuples).

    :class:`Robots`, :class:`Tick`, :class:`WorldGraph`, :class:`Plans`, :class:`Rules` and
    :class:`SampleLog`, in their fields' order: views of the swarm's arrays, made at every call
    (after the engine has grown the sample buffer, the world has been damaged, the plan book has
    grown) as tuple displays, with no call per struct (this runs every tick). ``costs``: the
    plans' costs to the targets (the RL(Q) kernel's potentials; stacked when the book changes),
    else an empty array.
    """
    a, world, school, s = ctx.arrays, ctx.world, ctx.school, ctx.samples
    graph = world.graph
    return (
        (a.node, a.target, a.carrying, a.teacher, a.plan, a.activity, a.reward, a.delivered,
         a.damage, a.recent),
        (int(ctx.tick), ctx.random.u),
        (int(graph.home), world.site_mask, world.targets, graph.indptr, graph.indices, graph.cost),
        (school.plan_tables(), school.plan_costs() if costs else _NO_COSTS, school.epsilons()),
        (float(ctx.locate_p), float(ctx.pickup_reward), float(ctx.dropoff_reward),
         float(ctx.retarget_p), float(ctx.failure_penalty), bool(ctx.explore),
         bool(ctx.random_fallback), bool(ctx.loop_guard)),
        (s.count, s.tick, s.src, s.dst, s.cost, s.failed, s.teacher),
    )  # fmt: skip
