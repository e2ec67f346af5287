"""Robot state as a structure of arrays, per-tick random draws, sample and reward-event buffers.

The batched leaves (:mod:`~edlc.sim.rescue.leaves`) read and write these arrays for the index
array of agents that reach a node, so the whole swarm ticks with a handful of numpy calls per
node, whatever its size; the reference leaves (:mod:`~edlc.sim.rescue.reference`) read and write
them element by element, one robot at a time (the ``*_one`` methods of the buffers).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edlc._jit import njit
from edlc.sim.rescue.samples import Samples

__all__ = [
    "GROUPS",
    "INITIAL_BYTES",
    "INITIAL_CAPACITY",
    "RECENT",
    "SAMPLE_RECORD",
    "SampleBuffer",
    "SwarmArrays",
    "TickEvents",
    "TickRandom",
    "group_of",
    "initial_capacity",
]

RECENT = 8
"""How many of its last nodes a robot remembers (loop guard, see :mod:`edlc.sim.rescue.leaves`)."""

GROUPS = 2
"""Decision groups of a plan: 0 = toward home (target 0), 1 = toward the victim sites. Each group is
one ``move`` node of the rescue XBT, so with crossover a student may follow two teachers."""


def group_of(target: np.ndarray) -> np.ndarray:
    """Decision group of each target index (0 for home and for no target, else 1)."""
    return (target > 0).astype(np.intp)


@dataclass
class SwarmArrays:
    """The state of N robots, one array entry per robot.

    Attributes:
        node: Current graph node.
        target: Index into the world's target list (0 = home, 1.. = victim sites), -1 = none.
        carrying: Whether the robot carries a victim.
        teacher: ``(N, GROUPS)`` index of the teacher whose decisions the robot follows, per
            decision group (0: the way home, 1: the way to victim sites; -1: none yet).
        plan: ``(N, GROUPS)`` slot in the plan book of the table used per group (-1: none yet).
        activity: :class:`~edlc.codes.Activity` code of the branch run in the last tick.
        reward: Reward obtained in the current tick (reset at the start of each tick).
        delivered: Reward since the last delivery (compared with the plan's promise).
        damage: Move cost since the last delivery.
        recent: ``(N, RECENT)`` the nodes the robot left in its last moves toward its current
            target (-1: none), a ring indexed by ``tick % RECENT``.
    """

    node: np.ndarray
    target: np.ndarray
    carrying: np.ndarray
    teacher: np.ndarray
    plan: np.ndarray
    activity: np.ndarray
    reward: np.ndarray
    delivered: np.ndarray
    damage: np.ndarray
    recent: np.ndarray

    @classmethod
    def create(cls, n: int, home: int) -> SwarmArrays:
        """N robots at ``home`` with no target, no plan and nothing carried."""
        return cls(
            node=np.full(n, home, dtype=np.int32),
            target=np.full(n, -1, dtype=np.int32),
            carrying=np.zeros(n, dtype=bool),
            teacher=np.full((n, GROUPS), -1, dtype=np.int32),
            plan=np.full((n, GROUPS), -1, dtype=np.int32),
            activity=np.zeros(n, dtype=np.int8),
            reward=np.zeros(n, dtype=np.float64),
            delivered=np.zeros(n, dtype=np.float64),
            damage=np.zeros(n, dtype=np.float64),
            recent=np.full((n, RECENT), -1, dtype=np.int32),
        )

    def __len__(self) -> int:
        return int(self.node.shape[0])


class TickRandom:
    """Uniform draws for every robot and purpose, made once at the start of each tick.

    Leaves read ``u[purpose][agent]`` instead of drawing themselves, so the outcome does not depend
    on the order in which agents are evaluated: the batched evaluator (all agents per node) and the
    reference interpreter (one agent through the whole tree, then the next) see the same numbers.
    One ``Generator.random`` call per tick for the whole swarm.
    """

    PURPOSES = ("locate", "retarget", "retarget_pick", "explore", "explore_pick")
    locate: np.ndarray
    retarget: np.ndarray
    retarget_pick: np.ndarray
    explore: np.ndarray
    explore_pick: np.ndarray

    def __init__(self, rng: np.random.Generator, n: int) -> None:
        self._rng = rng
        self._n = n
        self.u = np.zeros((len(self.PURPOSES), n), dtype=np.float64)
        for row, name in enumerate(self.PURPOSES):
            setattr(self, name, self.u[row])

    def draw(self) -> None:
        """Refill all rows (in place: the row attributes stay valid views)."""
        self._rng.random(out=self.u)


SAMPLE_RECORD = np.dtype(
    [
        ("tick", np.int64),
        ("cost", np.float64),
        ("src", np.int32),
        ("dst", np.int32),
        ("teacher", np.int32),
        ("failed", np.bool_),
    ],
    align=True,
)
"""One held sample: 32 bytes, every field of a move in one place (one cache line per two)."""


INITIAL_CAPACITY = 1024
"""The most samples per robot a new buffer has room for (:func:`initial_capacity`)."""
INITIAL_BYTES = 256 << 20
"""... and the most bytes a new buffer takes."""


def initial_capacity(n: int) -> int:
    """Room per robot of a new buffer of ``n`` robots (a power of two, at least 64).

    :data:`INITIAL_CAPACITY` within :data:`INITIAL_BYTES`. A robot far from home for three
    episodes at ``large`` holds about 600 samples; growing from 64 there took four copies (0.4 s,
    the old and the new arrays at once), so a swarm of 10,000 starts at 512. At 100,000 robots the
    start is 64 again: room the robots do not fill would not stay free (numpy asks for huge pages
    on large arrays, so one sample commits 2 MB of rows).
    """
    room = 64
    while room * 2 <= INITIAL_CAPACITY and room * 2 * n * SAMPLE_RECORD.itemsize <= INITIAL_BYTES:
        room *= 2
    return room


class SampleBuffer:
    """Per-robot buffers of the move samples a student collects until it hands them in.

    A sample is one attempted move: ``(tick, src, dst, cost, failed)`` and the teacher whose
    decision it followed. The samples are records (:data:`SAMPLE_RECORD`) in an ``(N, capacity)``
    array with a fill count per robot; capacity doubles when a robot's buffer is full. The
    attributes ``tick``, ``src``, ``dst``, ``cost``, ``failed`` and ``teacher`` are ``(N,
    capacity)`` views of one field each, so a move writes one record, not six columns: at 10,000
    robots that was six cache misses a move, and the kernel's largest cost (``docs/
    performance.md``).
    """

    tick: np.ndarray
    src: np.ndarray
    dst: np.ndarray
    cost: np.ndarray
    failed: np.ndarray
    teacher: np.ndarray

    def __init__(self, n: int, capacity: int | None = None) -> None:
        self.count = np.zeros(n, dtype=np.int64)
        room = initial_capacity(n) if capacity is None else capacity
        self._hold(np.zeros((n, room), dtype=SAMPLE_RECORD))

    def _hold(self, records: np.ndarray) -> None:
        """Keep ``records`` and point the field views at it."""
        self.records = records
        for name in ("tick", "cost", "src", "dst", "teacher", "failed"):
            setattr(self, name, records[name])

    @property
    def capacity(self) -> int:
        """Samples per robot that fit before the buffers grow."""
        return int(self.records.shape[1])

    def grow(self, needed: int) -> None:
        """Make room for at least ``needed`` samples per robot (capacity doubles).

        The new slots are zeros; the old ones are copied as bytes (a structured copy field by
        field is ten times slower).
        """
        old = self.records
        cap = self.capacity
        while cap < needed:
            cap *= 2
        if cap == old.shape[1]:
            return
        n, width = old.shape[0], old.shape[1] * SAMPLE_RECORD.itemsize
        new = np.zeros((n, cap), dtype=SAMPLE_RECORD)
        if n:
            new.view(np.uint8).reshape(n, -1)[:, :width] = old.view(np.uint8).reshape(n, -1)
        self._hold(new)

    def append(
        self,
        robots: np.ndarray,
        tick: int,
        src: np.ndarray,
        dst: np.ndarray,
        cost: np.ndarray,
        failed: np.ndarray | bool,
        teacher: np.ndarray | int = -1,
    ) -> None:
        """Append one sample for each robot in ``robots`` (each robot at most once per call).

        ``teacher`` is the teacher whose decision the move followed (who gets the sample).
        """
        if robots.size == 0:
            return
        slot = self.count[robots]
        top = int(slot.max()) + 1
        if top > self.capacity:
            self.grow(top)
        self.tick[robots, slot] = tick
        self.src[robots, slot] = src
        self.dst[robots, slot] = dst
        self.cost[robots, slot] = cost
        self.failed[robots, slot] = failed
        self.teacher[robots, slot] = teacher
        self.count[robots] = slot + 1

    def append_one(
        self, robot: int, tick: int, src: int, dst: int, cost: float, failed: bool, teacher: int
    ) -> None:
        """Append one sample of one robot (the per-robot form of :meth:`append`)."""
        slot = int(self.count[robot])
        if slot + 1 > self.capacity:
            self.grow(slot + 1)
        self.tick[robot, slot] = tick
        self.src[robot, slot] = src
        self.dst[robot, slot] = dst
        self.cost[robot, slot] = cost
        self.failed[robot, slot] = failed
        self.teacher[robot, slot] = teacher
        self.count[robot] = slot + 1

    def take(self, robots: np.ndarray) -> tuple[Samples, np.ndarray]:
        """Remove and return the samples of ``robots`` and the teacher each one belongs to.

        Samples are ordered by robot, then by time.
        """
        robots = np.asarray(robots, np.int64)
        total = int(self.count[robots].sum())
        out = Samples.allocate(total)
        teacher = np.empty(total, np.int32)
        _take_rows(
            robots,
            (self.count, self.tick, self.src, self.dst, self.cost, self.failed, self.teacher),
            (out.tick, out.src, out.dst, out.cost, out.failed, out.robot, teacher),
        )
        return out, teacher

    def pending(self) -> int:
        """Number of samples not handed in yet."""
        return int(self.count.sum())


class TickEvents:
    """Reward events of one tick, appended by leaves, read once by the recorder."""

    def __init__(self) -> None:
        self._robots: list[np.ndarray] = []
        self._kinds: list[np.ndarray] = []
        self._values: list[np.ndarray] = []

    def clear(self) -> None:
        """Forget the events of the previous tick."""
        self._robots.clear()
        self._kinds.clear()
        self._values.clear()

    def add(self, robots: np.ndarray, kind: int, values: np.ndarray | float) -> None:
        """Append one event per robot."""
        if robots.size:
            self._robots.append(np.asarray(robots, dtype=np.int32))
            self._kinds.append(np.full(robots.size, kind, dtype=np.int8))
            self._values.append(np.broadcast_to(np.asarray(values, np.float64), robots.shape))

    def add_one(self, robot: int, kind: int, value: float) -> None:
        """Append one event of one robot (the per-robot form of :meth:`add`)."""
        self._robots.append(np.full(1, robot, dtype=np.int32))
        self._kinds.append(np.full(1, kind, dtype=np.int8))
        self._values.append(np.full(1, value, dtype=np.float64))

    def extend(self, robots: np.ndarray, kinds: np.ndarray, values: np.ndarray) -> None:
        """Append events of one or more robots, each with its own kind (arrays of one length)."""
        if robots.size:
            self._robots.append(np.asarray(robots, dtype=np.int32))
            self._kinds.append(np.asarray(kinds, dtype=np.int8))
            self._values.append(np.asarray(values, dtype=np.float64))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(robot, kind, value)`` ordered by robot, then in the order they happened."""
        if not self._robots:
            return np.zeros(0, np.int32), np.zeros(0, np.int8), np.zeros(0, np.float64)
        if len(self._robots) == 1:  # one call's events (the compiled engine): already in order
            robot = self._robots[0]
            if robot.size < 2 or bool(np.logical_and.reduce(robot[1:] >= robot[:-1])):
                return robot, self._kinds[0], np.ascontiguousarray(self._values[0])
        robot = np.concatenate(self._robots)
        order = np.argsort(robot, kind="stable")
        return (
            robot[order],
            np.concatenate(self._kinds)[order],
            np.concatenate(self._values)[order],
        )


@njit
def _take_rows(robots, buffer_columns, out_columns):
    """Copy the filled slots of ``robots``, robot by robot, and empty their buffers.

    ``buffer_columns``: the buffer's ``(count, tick, src, dst, cost, failed, teacher)`` (the
    fields of :class:`~edlc.sim.rescue.structs.SampleLog`); ``out_columns``: the samples'
    ``(tick, src, dst, cost, failed, robot, teacher)``, one row per sample taken.
    """
    count, tick, src, dst, cost, failed, teacher = buffer_columns
    o_tick, o_src, o_dst, o_cost, o_failed, o_robot, o_teacher = out_columns
    n = 0
    for r in robots:
        for j in range(count[r]):
            o_tick[n] = tick[r, j]
            o_src[n] = src[r, j]
            o_dst[n] = dst[r, j]
            o_cost[n] = cost[r, j]
            o_failed[n] = failed[r, j]
            o_robot[n] = r
            o_teacher[n] = teacher[r, j]
            n += 1
        count[r] = 0
