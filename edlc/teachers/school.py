"""The school at home: the teachers a swarm meets, its students' plans, trust and messages.

The school is the only place where students and teachers meet (``home_visit`` of the rescue XBT),
so everything between them passes here and is logged as messages for ``/messages``:

* ``report`` (student -> teacher): the samples gathered since the last visit go to the teacher
  whose decision each move followed (with ``report_all``: to every teacher, the paper's combined
  experiment).
* ``plan_request`` / ``plan`` (student -> teacher -> student): the student picks a teacher and, if
  that teacher has a plan the student does not hold, asks for it; the plan passes the
  :class:`~edlc.teachers.channel.Channel` (noise: mutation; bandwidth: partial tables) and the
  student accepts it with probability ``min(1, trust)``. With a single teacher there is nothing to
  choose: students always accept.

**Choosing a teacher** (several teachers): teacher ``t`` with probability proportional to
``trust[t] * rate[t]``, where ``rate`` is the reward per tick the teacher advertises now
(:meth:`~edlc.teachers.advert.Advert.rate`: its plan's round trip slowed by its exploration, moved
toward what its students reported at their deliveries; see :mod:`edlc.teachers.advert`). With
**crossover** the choice is made per decision group (the two ``move`` nodes of the rescue XBT:
toward home and toward the victim sites), so a student may navigate home with one teacher's table
and to the sites with another's.

**Trust** (design §6, after the HADES demo): at each delivery at home, for every teacher whose
decisions the student used since its last delivery,
``trust <- trust * (reward + 1) / (promised + 1) * (expected_damage + 1) / (damage + 1)``, where
``reward`` (pick-up + drop-off) and ``damage`` (movement cost) are what the student got since its
last delivery and ``promised = expected_reward + expected_damage`` and ``expected_damage`` are the
plan's promises for one delivery (the model's round trip: trust asks whether the teacher's map
holds). The school also reports each delivery's damage and ticks to every teacher followed
(:meth:`~edlc.teachers.base.Teacher.observe_delivery`), at the start of the next tick and in robot
order, so that all students of a tick see the same advertisements in every engine.

Trust is relative, in two ways. (1) Each student judges a factor against its own experience: trust
is multiplied by ``factor / baseline`` where ``log(baseline)`` is the running mean (rate 0.3) of
the student's log factors over all its deliveries, so an honest teacher whose plans cost what plans
usually cost keeps its trust, and only a teacher that promises more than the others loses it.
Without this an honest teacher would lose trust too, since waiting at sites and re-targeting always
cost more than a promised round trip, and the unused teachers would gain relative to it. (2) After
each update a student's trust values are divided by their maximum, so its most trusted teacher has
trust 1 (its plans are always accepted) and the others keep their ratio to it (kept above
``1e-3``).

Plans live in a :class:`PlanBook` (students hold slot numbers; tables are shared unless the channel
changed them). A teacher's exploration rate is broadcast: students use the *current* epsilon of the
teacher whose decisions they follow (as in the original code), while tables change only at home
visits. A teacher may replan within an episode (:meth:`~edlc.teachers.base.Teacher.begin_tick`): its
new plan is published at once and taken at the students' next home visits.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from edlc.sim.rescue.arrays import GROUPS
from edlc.teachers.advert import Advert
from edlc.teachers.channel import Channel
from edlc.teachers.messages import MessageKind, MessageLog
from edlc.teachers.plan import Plan
from edlc.teachers.school_kernels import choose_offers, deliver, note_reports, pick_teacher

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.sim.graph import NavGraph
    from edlc.sim.rescue.arrays import SwarmArrays
    from edlc.sim.rescue.samples import Samples

__all__ = ["TRUST_RANGE", "MessageKind", "MessageLog", "PlanBook", "School"]

TRUST_RANGE = (1e-3, 1e3)
_MIN_RATE = 1e-6
"""Weight floor of a teacher whose advertisement promises nothing (no site reachable)."""
BASELINE_RATE = 0.3
"""Rate of the running mean of a student's log trust factors (its own baseline)."""


class PlanBook:
    """Distinct plans in slots, with their next-hop tables stacked for vectorized lookups."""

    def __init__(self) -> None:
        self.plans: list[Plan] = []
        self._stack: np.ndarray | None = None
        self._costs: np.ndarray | None = None
        self._promises: np.ndarray | None = None

    def add(self, plan: Plan) -> int:
        """Store a plan; return its slot."""
        self.plans.append(plan)
        self._stack = self._costs = self._promises = None
        return len(self.plans) - 1

    @property
    def promises(self) -> np.ndarray:
        """``(P, 2)`` each slot's expected (reward, damage) per delivery."""
        if self._promises is None:
            self._promises = np.array(
                [(p.expected_reward, p.expected_damage) for p in self.plans], np.float64
            ).reshape(-1, 2)
        return self._promises

    @property
    def tables(self) -> np.ndarray:
        """``(P, K, n)`` next-hop tables of all slots."""
        if self._stack is None:
            self._stack = np.stack([p.next_hop for p in self.plans])
        return self._stack

    @property
    def costs(self) -> np.ndarray:
        """``(P, K, n)`` the plans' costs to each target (``inf`` where unknown)."""
        if self._costs is None:
            self._costs = np.stack([p.cost_to_target for p in self.plans])
        return self._costs

    def compact(self, in_use: np.ndarray, keep: Sequence[int]) -> np.ndarray:
        """Drop slots nobody holds (except ``keep``); return the old -> new slot map."""
        used = np.zeros(len(self.plans), bool)
        held = in_use[in_use >= 0]
        used[held] = True
        used[list(keep)] = True
        remap = np.full(len(self.plans) + 1, -1, np.int32)
        remap[:-1][used] = np.arange(int(used.sum()), dtype=np.int32)
        self.plans = [p for p, u in zip(self.plans, used, strict=True) if u]
        self._stack = self._costs = self._promises = None
        return remap


class _Students(Protocol):
    """What :meth:`School.begin_episode` reads of the swarm: its arrays (``plan`` slots)."""

    @property
    def arrays(self) -> SwarmArrays:
        """The robots' arrays."""
        ...


class School:
    """The teachers at home for one swarm (the :class:`~edlc.sim.rescue.home.Home` of its robots).

    Args:
        teachers: The teachers (order = teacher index).
        n_students: Swarm size.
        rng: Source of the choice, acceptance and channel draws.
        group_nodes: XBT node id of each decision group (for the messages).
        channel: The teacher/student channel (default: perfect).
        base_trust: Initial trust of every student in every teacher.
        crossover: Choose a teacher per decision group.
        report_all: Hand every sample to every teacher.
    """

    def __init__(
        self,
        teachers: Sequence[Any],
        n_students: int,
        rng: np.random.Generator,
        *,
        group_nodes: Sequence[str] = ("move", "move"),
        channel: Channel | None = None,
        base_trust: float = 1.0,
        crossover: bool = False,
        report_all: bool = False,
    ) -> None:
        self.teachers = list(teachers)
        self.group_nodes = list(group_nodes)
        # The ``node`` of a plan message, per bit mask of the groups asked for.
        self._asked_nodes = [
            ",".join(self.group_nodes[g] for g in range(GROUPS) if mask >> g & 1)
            for mask in range(1 << GROUPS)
        ]
        self.channel = channel or Channel()
        self.crossover = bool(crossover)
        self.report_all = bool(report_all)
        self.book = PlanBook()
        n_t = len(self.teachers)
        self.current = np.full(n_t, -1, np.int32)
        self.source = np.full((n_students, GROUPS), -1, np.int32)  # teacher slot a copy came from
        self.live_epsilon = np.zeros(n_t + 1, np.float64)  # index -1: no teacher
        self.trust = np.full((n_students, n_t), float(base_trust))
        # Teachers followed since the last delivery, and the (reward, damage) they promised.
        self.used = np.zeros((n_students, n_t), bool)
        self.baseline = np.full(n_students, np.nan)  # running mean of log trust factors
        self.promised = np.zeros((n_students, n_t, 2), np.float64)
        self.last_delivery = np.zeros(n_students, np.int64)  # tick of each student's last one
        self._observed: list[tuple[int, int, float, int]] = []  # (robot, teacher, damage, ticks)
        self.offered = np.zeros(n_t, np.int64)
        self.accepted = np.zeros(n_t, np.int64)
        self.messages = MessageLog.empty()
        self.handed: list[tuple[int, Any]] = []  # (teacher, Samples) handed in this tick
        self._rng = rng
        self._u = np.zeros((1 + GROUPS, n_students))  # [0]: accept, [1:]: choice per group
        # Kernel outputs: offers (robot, teacher, groups bit mask, accepted), observations.
        self._where = np.full(n_students, -1, np.int64)  # scratch of note_reports
        self._owned = np.zeros(n_t, np.int64)  # samples per teacher of a visit
        room = n_students * max(GROUPS, n_t)
        self._offers = (np.zeros(room, np.int64), np.zeros(room, np.int64))
        self._offer_groups = np.zeros(room, np.int64)
        self._offer_accepted = np.zeros(room, np.bool_)
        self._obs = (
            np.zeros(room, np.int64),
            np.zeros(room, np.int64),
            np.zeros(room, np.float64),
            np.zeros(room, np.int64),
        )
        self.tick = 0
        for t, teacher in enumerate(self.teachers):
            self.current[t] = self.book.add(teacher.plan())
            self.live_epsilon[t] = teacher.epsilon

    # -- run-loop hooks ---------------------------------------------------------------------------
    def begin_tick(self, tick: int) -> None:
        """Start a tick: clear the message log, draw the choice and acceptance numbers."""
        self.tick = tick
        self.messages.clear()
        self.handed.clear()
        self._rng.random(out=self._u)
        # Last tick's deliveries reach the teachers now, in robot order: within a tick every
        # student sees the same advertisements, whatever order the engine ticked them in.
        for _, t, damage, ticks in sorted(self._observed, key=lambda o: o[0]):
            self.teachers[t].observe_delivery(damage, ticks)
        self._observed.clear()
        for t, teacher in enumerate(self.teachers):
            if teacher.begin_tick():  # replanned within the episode: publish the new plan
                self.current[t] = self.book.add(teacher.plan())
                self.live_epsilon[t] = teacher.epsilon

    def begin_episode(self, episode: int, swarm: _Students) -> None:
        """Let every teacher update (fold samples, recompute), then publish the new plans."""
        for teacher in self.teachers:
            teacher.begin_episode(episode)
        remap = self.book.compact(swarm.arrays.plan, [int(s) for s in self.current])
        swarm.arrays.plan[:] = remap[swarm.arrays.plan]
        self.source[:] = -1  # every teacher has a new plan: old copies are all out of date
        for t, teacher in enumerate(self.teachers):
            self.current[t] = self.book.add(teacher.plan())
            self.live_epsilon[t] = teacher.epsilon
        self.offered.fill(0)
        self.accepted.fill(0)

    def end_episode(self) -> None:
        """Tell every teacher the episode is over."""
        for teacher in self.teachers:
            teacher.end_episode()

    # -- what the leaves use ----------------------------------------------------------------------
    def epsilon_of(self, teacher: np.ndarray) -> np.ndarray:
        """The current exploration rate of each robot's teacher (0 without one)."""
        return self.live_epsilon[teacher]

    def epsilon_one(self, teacher: int) -> float:
        """The current exploration rate of one teacher index (0 for -1: no teacher)."""
        return float(self.live_epsilon[teacher])

    def epsilons(self) -> np.ndarray:
        """Every teacher's current exploration rate, then 0 (index -1: no teacher)."""
        return self.live_epsilon

    def plan_tables(self) -> np.ndarray:
        """``(P, K, n)`` the next-hop tables of every plan slot (what :meth:`next_hop` reads)."""
        return self.book.tables

    def plan_costs(self) -> np.ndarray:
        """``(P, K, n)`` the plans' costs to each target of every slot (``inf`` where unknown)."""
        return self.book.costs

    def next_hop(self, plan: np.ndarray, target: np.ndarray, node: np.ndarray) -> np.ndarray:
        """Next hop of each robot's plan toward its target (-1 without plan or target)."""
        valid = (plan >= 0) & (target >= 0)
        if valid.all():
            return self.book.tables[plan, target, node].astype(np.int64)
        out = np.full(plan.shape, -1, np.int64)
        out[valid] = self.book.tables[plan[valid], target[valid], node[valid]]
        return out

    def next_hop_one(self, plan: int, target: int, node: int) -> int:
        """Next hop of one plan slot toward a target (-1 without plan or target)."""
        if plan < 0 or target < 0:
            return -1
        return int(self.book.tables[plan, target, node])

    def cost_to_target_one(self, plan: int, target: int, node: int) -> float:
        """The plan's cost from ``node`` to a target (``inf`` without plan, target or path)."""
        if plan < 0 or target < 0:
            return float("inf")
        return float(self.book.costs[plan, target, node])

    def cost_to_target(self, plan: np.ndarray, target: np.ndarray, node: np.ndarray) -> np.ndarray:
        """The plans' cost from ``node`` to the target (``inf`` without plan, target or path)."""
        valid = (plan >= 0) & (target >= 0)
        out = np.full(plan.shape, np.inf)
        out[valid] = self.book.costs[plan[valid], target[valid], node[valid]]
        return out

    def visit(
        self,
        robots: np.ndarray,
        samples: Samples,
        owner: np.ndarray,
        arrays: SwarmArrays,
        graph: NavGraph,
    ) -> None:
        """Robots at home: report samples to their teachers, then choose and take plans.

        Args:
            robots: Index array of the visiting robots.
            samples: Their samples since the last visit (robot by robot, in time order).
            owner: The teacher whose decision each sample followed.
            arrays: The swarm's arrays (``plan`` and ``teacher`` are updated).
            graph: The true graph (the channel's repair of a partial table uses it).
        """
        robots = np.asarray(robots, np.int64)
        reports = self._hand_in(robots, samples, owner, arrays) if len(samples) else None
        single = len(self.teachers) == 1  # nothing to choose: no advertisement needed yet
        adverts = None if single else [teacher.advertise() for teacher in self.teachers]
        offer_robot, offer_teacher = self._offers
        n = choose_offers(
            robots, self._u, self.trust, self._rates(adverts), self.source, self.current,
            arrays.teacher, self.crossover, offer_robot, offer_teacher, self._offer_groups,
            self._offer_accepted,
        )  # fmt: skip
        if reports is None:
            reports = np.zeros((robots.size, len(self.teachers)), np.int64)
        at, reported_to = np.nonzero(reports)  # (robot position, teacher), in message order
        if n == 0:  # the common case: reports only, in robot order
            self.messages.extend(
                MessageKind.REPORT, robots[at].tolist(), reported_to.tolist(),
                reports[at, reported_to].tolist(),
            )  # fmt: skip
            return
        if adverts is None:
            adverts = [t.advertise() for t in self.teachers]
        if self.channel.perfect:  # every offer at once: no loop over the students
            self._take_offers(robots, reports, at, reported_to, n, adverts, arrays)
        else:  # each accepted offer draws its own noise and makes its own table
            self._offer_one_by_one(robots, reports, at, reported_to, n, adverts, arrays, graph)

    def _offer_one_by_one(
        self,
        robots: np.ndarray,
        reports: np.ndarray,
        at: np.ndarray,
        reported_to: np.ndarray,
        n: int,
        adverts: list[Advert],
        arrays: SwarmArrays,
        graph: NavGraph,
    ) -> None:
        """The first ``n`` offers of :func:`choose_offers`, in order, each through the channel."""
        offer_robot, offer_teacher = self._offers
        offers = zip(
            offer_robot[:n].tolist(),
            offer_teacher[:n].tolist(),
            self._offer_groups[:n].tolist(),
            self._offer_accepted[:n].tolist(),
            strict=True,
        )
        pending = next(offers, None)
        reported = zip(
            at.tolist(), reported_to.tolist(), reports[at, reported_to].tolist(), strict=True
        )
        report = next(reported, None)
        for i, r in enumerate(robots.tolist()):
            while report is not None and report[0] == i:
                self.messages.add(MessageKind.REPORT, r, report[1], samples=report[2])
                report = next(reported, None)
            while pending is not None and pending[0] == r:
                _, t, mask, accepted = pending
                self._offer(arrays, graph, r, t, mask, accepted, adverts[t].expected_reward)
                pending = next(offers, None)

    def _take_offers(
        self,
        robots: np.ndarray,
        reports: np.ndarray,
        at: np.ndarray,
        reported_to: np.ndarray,
        n: int,
        adverts: list[Advert],
        arrays: SwarmArrays,
    ) -> None:
        """The first ``n`` offers of :func:`choose_offers` over a perfect channel, all at once.

        The same as :meth:`_offer` for each in turn: the accepted plans are taken as they are
        (the teachers' current slots), and the messages are logged in the same order (per robot:
        its reports, then each offer's request and plan).
        """
        robot, teacher = self._offers[0][:n], self._offers[1][:n]
        mask, accepted = self._offer_groups[:n], self._offer_accepted[:n]
        slot = self.current[teacher]
        np.add.at(self.offered, teacher, 1)
        np.add.at(self.accepted, teacher[accepted], 1)
        n_targets = np.array([p.next_hop.shape[0] for p in self.book.plans], np.int64)[slot]
        n_nodes = np.array([p.next_hop.shape[1] for p in self.book.plans], np.int64)[slot]
        rows = np.zeros(n, np.int64)
        for g in range(GROUPS):
            asked = (mask >> g & 1).astype(bool)
            rows += np.where(asked, 1 if g == 0 else n_targets - 1, 0)  # _group_rows(g)
            take = asked & accepted
            who = robot[take]
            arrays.plan[who, g] = slot[take]
            arrays.teacher[who, g] = teacher[take]
            self.source[who, g] = slot[take]
        node = [self._asked_nodes[m] for m in mask.tolist()]
        where = self._where
        where[robots] = np.arange(robots.size)
        position = where[robot]
        where[robots] = -1
        n_t, n_reports = len(self.teachers), at.size
        # Order: by robot position, reports (by teacher) before offers (in order).
        key = np.concatenate([at * (n_t + 2 * n) + reported_to,
                              np.repeat(position * (n_t + 2 * n) + n_t + 2 * np.arange(n), 2)
                              + np.tile([0, 1], n)])  # fmt: skip
        order = np.argsort(key, kind="stable").tolist()
        zeros = [0] * (n_reports + 2 * n)

        def column(report: list, request: list, plan: list) -> list:
            values = report + [v for pair in zip(request, plan, strict=True) for v in pair]
            return [values[i] for i in order]

        zero_offers, empty = [0] * n, [0.0] * n
        self.messages.extend_columns(
            kind=column([int(MessageKind.REPORT)] * n_reports, [int(MessageKind.PLAN_REQUEST)] * n,
                        [int(MessageKind.PLAN)] * n),
            robot=column(robots[at].tolist(), robot.tolist(), robot.tolist()),
            teacher=column(reported_to.tolist(), teacher.tolist(), teacher.tolist()),
            entries=column([0] * n_reports, zero_offers, (rows * n_nodes).tolist()),
            corrupted=zeros,
            dropped=zeros,
            expected_reward=column([0.0] * n_reports, empty,
                                   [float(adverts[t].expected_reward) for t in teacher.tolist()]),
            epsilon=column([0.0] * n_reports, empty, self.live_epsilon[teacher].tolist()),
            samples=column(reports[at, reported_to].tolist(), zero_offers, zero_offers),
            accepted=column([False] * n_reports, [False] * n, accepted.tolist()),
            node=column([""] * n_reports, node, node),
        )  # fmt: skip

    def _hand_in(
        self, robots: np.ndarray, samples: Samples, owner: np.ndarray, arrays: SwarmArrays
    ) -> np.ndarray:
        """Hand the samples to their teachers; ``(len(robots), T)`` how many each robot reported.

        First note whose decisions they followed, with that teacher's promises: the trust update
        at a delivery (after the visit of the same tick) must judge the plans the trip was made
        with, not those the student takes now.
        """
        n_t = len(self.teachers)
        reports = np.zeros((robots.size, n_t), np.int64)
        owned = self._owned
        note_reports(
            robots, samples.robot, np.asarray(owner, np.int32), arrays.teacher, arrays.plan,
            self.book.promises, self.used, self.promised, self.report_all, self._where, reports,
            owned,
        )  # fmt: skip
        for t, (teacher, count) in enumerate(zip(self.teachers, owned.tolist(), strict=True)):
            if count == 0:
                continue
            batch = samples if count == len(samples) else samples.select(owner == t)
            teacher.learn(batch)
            self.handed.append((t, batch))
        return reports

    def pick(self, robot: int, u: float) -> int:
        """The teacher a student picks with draw ``u`` (probability: ``trust * rate`` / sum)."""
        return int(pick_teacher(self.trust[robot], self._rates(), float(u)))

    def _rates(self, adverts: list[Advert] | None = None) -> np.ndarray:
        """Each teacher's advertised reward per tick now, floored (the weights of the choice)."""
        if len(self.teachers) == 1:
            return np.ones(1)
        if adverts is None:
            adverts = [teacher.advertise() for teacher in self.teachers]
        return np.maximum(np.array([a.rate for a in adverts], np.float64), _MIN_RATE)

    def _offer(
        self,
        arrays: SwarmArrays,
        graph: NavGraph,
        r: int,
        t: int,
        mask: int,
        accepted: bool,
        expected_reward: float,
    ) -> None:
        """Offer teacher ``t``'s plan for the groups in bit mask ``mask``; take it if accepted."""
        groups = [g for g in range(GROUPS) if mask >> g & 1]
        slot = int(self.current[t])
        plan = self.book.plans[slot]
        n_targets, n_nodes = plan.next_hop.shape
        node = self._asked_nodes[mask]
        self.offered[t] += 1
        self.messages.add(MessageKind.PLAN_REQUEST, r, t, node=node)
        entries = sum(_group_rows(g, n_targets).size for g in groups) * n_nodes
        corrupted = dropped = 0
        new_slot = slot
        if accepted:
            self.accepted[t] += 1
            if not self.channel.perfect:
                rows = np.concatenate([_group_rows(g, n_targets) for g in groups])
                held = [int(arrays.plan[r, g]) for g in groups]
                previous = _previous_rows(self.book, held, groups, plan.next_hop.shape)
                received, corrupted, dropped = self.channel.transmit(
                    plan.next_hop[rows], previous, graph, self._rng
                )
                table = plan.next_hop.copy()
                table[rows] = received
                new_slot = self.book.add(plan.replace(next_hop=table))
            for g in groups:
                arrays.plan[r, g] = new_slot
                arrays.teacher[r, g] = t
                self.source[r, g] = slot
        self.messages.add(
            MessageKind.PLAN,
            r,
            t,
            entries=entries,
            corrupted=corrupted,
            dropped=dropped,
            expected_reward=float(expected_reward),
            epsilon=float(self.live_epsilon[t]),
            accepted=accepted,
            node=node,
        )

    def delivered(self, robots: np.ndarray, arrays: SwarmArrays) -> None:
        """Deliveries at home: update trust in the teachers the students followed, reset tallies."""
        if robots.size == 0:
            return
        lo, hi = TRUST_RANGE
        n = deliver(
            np.asarray(robots, np.int64), arrays.delivered, arrays.damage, self.tick,
            self.last_delivery, self.trust, self.baseline, self.used, self.promised, lo, hi,
            BASELINE_RATE, *self._obs,
        )  # fmt: skip
        if n:
            self._observed.extend(zip(*(column[:n].tolist() for column in self._obs), strict=True))

    def mean_trust(self) -> np.ndarray:
        """Mean trust of the students in each teacher."""
        return self.trust.mean(axis=0)


def _group_rows(group: int, n_targets: int) -> np.ndarray:
    """Rows of the next-hop table (targets) a decision group uses."""
    return np.arange(1) if group == 0 else np.arange(1, n_targets)


def _previous_rows(
    book: PlanBook, held: list[int], groups: list[int], shape: tuple[int, int]
) -> np.ndarray:
    """The rows the student holds now for these groups (-1 where it holds nothing)."""
    parts = []
    for slot, g in zip(held, groups, strict=True):
        rows = _group_rows(g, shape[0])
        if slot >= 0:
            parts.append(book.plans[slot].next_hop[rows])
        else:
            parts.append(np.full((rows.size, shape[1]), -1, np.int32))
    return np.concatenate(parts)
