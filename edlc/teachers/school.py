"""The school at home: the teachers a swarm meets, its students' plans, trust and messages.

The school is the only place where students and teachers meet (``home_visit`` of the rescue XBT),
so everything between them passes here and is logged as messages for ``/messages``. The rules
(reports, the choice of a teacher, plan requests and offers, trust) are in ``docs/teachers.md``
(the school). :class:`School` composes three parts and runs the protocol's phases in order:

* the plan book (:mod:`edlc.teachers.plan_book`): the plans in slots, their tables shared;
* the school state (:mod:`edlc.teachers.school_state`): trust, baselines, who follows whom, the
  hand-in and the deliveries;
* the offers (:mod:`edlc.teachers.offers`): adverts, the choice, the plans through the channel,
  the visit's messages.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from edlc.sim.rescue.arrays import GROUPS
from edlc.teachers.channel import Channel
from edlc.teachers.messages import MessageKind, MessageLog
from edlc.teachers.offers import (
    Offers,
    adverts,
    choose,
    log_visit,
    offer_plans,
    rates,
    tally_offers,
)
from edlc.teachers.plan_book import PlanBook
from edlc.teachers.school_kernels import pick_teacher
from edlc.teachers.school_state import (
    BASELINE_RATE,
    TRUST_RANGE,
    SchoolState,
    Visit,
    deliveries,
    hand_in,
    tell_teachers,
)

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.sim.graph import NavGraph
    from edlc.sim.rescue.arrays import SwarmArrays
    from edlc.sim.rescue.samples import Samples

__all__ = ["BASELINE_RATE", "TRUST_RANGE", "MessageKind", "MessageLog", "PlanBook", "School"]


class _Students(Protocol):
    """What :meth:`School.begin_episode` reads of the swarm: its arrays (``plan`` slots)."""

    @property
    def arrays(self) -> SwarmArrays:
        """The robots' arrays."""
        ...


def _in_state(name: str) -> Any:
    """A school attribute that is the field ``name`` of its :class:`SchoolState`."""
    return property(
        lambda school: getattr(school.state, name),
        lambda school, value: setattr(school.state, name, value),
        doc=f"``state.{name}`` (:class:`~edlc.teachers.school_state.SchoolState`).",
    )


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

    # The state's arrays under the school's own names (snapshots read and write them by name).
    current: np.ndarray = _in_state("current")
    source: np.ndarray = _in_state("source")
    live_epsilon: np.ndarray = _in_state("live_epsilon")
    trust: np.ndarray = _in_state("trust")
    used: np.ndarray = _in_state("used")
    baseline: np.ndarray = _in_state("baseline")
    promised: np.ndarray = _in_state("promised")
    last_delivery: np.ndarray = _in_state("last_delivery")
    offered: np.ndarray = _in_state("offered")
    accepted: np.ndarray = _in_state("accepted")
    _u: np.ndarray = _in_state("u")
    _observed: list[tuple[int, int, float, int]] = _in_state("observed")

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
        self.channel = channel or Channel()
        self.crossover = bool(crossover)
        self.report_all = bool(report_all)
        n_t = len(self.teachers)
        self.book = PlanBook()
        self.state = SchoolState.empty(n_students, n_t, base_trust)
        self.offers = Offers(n_students * max(GROUPS, n_t), self.group_nodes)
        self.messages = MessageLog.empty()
        self.handed: list[tuple[int, Any]] = []  # (teacher, Samples) handed in this tick
        self._rng = rng
        self.tick = 0
        for t in range(n_t):
            self.publish(t)

    def publish(self, t: int) -> None:
        """Put teacher ``t``'s plan in the book as its current one, with its exploration rate."""
        teacher = self.teachers[t]
        self.state.current[t] = self.book.add(teacher.plan())
        self.state.live_epsilon[t] = teacher.epsilon

    # -- run-loop hooks ---------------------------------------------------------------------------
    def begin_tick(self, tick: int) -> None:
        """Start a tick: clear the message log, draw the choice and acceptance numbers."""
        self.tick = tick
        self.messages.clear()
        self.handed.clear()
        self._rng.random(out=self.state.u)
        tell_teachers(self.state, self.teachers)
        for t, teacher in enumerate(self.teachers):
            if teacher.begin_tick():  # replanned within the episode: publish the new plan
                self.publish(t)

    def begin_episode(self, episode: int, swarm: _Students) -> None:
        """Let every teacher update (fold samples, recompute), then publish the new plans."""
        for teacher in self.teachers:
            teacher.begin_episode(episode)
        remap = self.book.compact(swarm.arrays.plan, [int(s) for s in self.state.current])
        swarm.arrays.plan[:] = remap[swarm.arrays.plan]
        self.state.source[:] = -1  # every teacher has a new plan: old copies are all out of date
        for t in range(len(self.teachers)):
            self.publish(t)
        self.state.offered.fill(0)
        self.state.accepted.fill(0)

    def end_episode(self) -> None:
        """Tell every teacher the episode is over."""
        for teacher in self.teachers:
            teacher.end_episode()

    # -- what the leaves use ----------------------------------------------------------------------
    def epsilon_of(self, teacher: np.ndarray) -> np.ndarray:
        """The current exploration rate of each robot's teacher (0 without one)."""
        return self.state.live_epsilon[teacher]

    def epsilon_one(self, teacher: int) -> float:
        """The current exploration rate of one teacher index (0 for -1: no teacher)."""
        return float(self.state.live_epsilon[teacher])

    def epsilons(self) -> np.ndarray:
        """Every teacher's current exploration rate, then 0 (index -1: no teacher)."""
        return self.state.live_epsilon

    def plan_tables(self) -> np.ndarray:
        """``(P, K, n)`` the next-hop tables of every plan slot (what :meth:`next_hop` reads)."""
        return self.book.tables

    def plan_costs(self) -> np.ndarray:
        """``(P, K, n)`` the plans' costs to each target of every slot (``inf`` where unknown)."""
        return self.book.costs

    def next_hop(self, plan: np.ndarray, target: np.ndarray, node: np.ndarray) -> np.ndarray:
        """Next hop of each robot's plan toward its target (-1 without plan or target)."""
        return self.book.next_hop(plan, target, node)

    def next_hop_one(self, plan: int, target: int, node: int) -> int:
        """Next hop of one plan slot toward a target (-1 without plan or target)."""
        return self.book.next_hop_one(plan, target, node)

    def cost_to_target_one(self, plan: int, target: int, node: int) -> float:
        """The plan's cost from ``node`` to a target (``inf`` without plan, target or path)."""
        return self.book.cost_to_target_one(plan, target, node)

    def cost_to_target(self, plan: np.ndarray, target: np.ndarray, node: np.ndarray) -> np.ndarray:
        """The plans' cost from ``node`` to the target (``inf`` without plan, target or path)."""
        return self.book.cost_to_target(plan, target, node)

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
        at_home = Visit(np.asarray(robots, np.int64), samples, owner, arrays, graph)
        state, offers = self.state, self.offers
        reports, handed = hand_in(state, at_home, self.teachers, self.book, self.report_all)
        self.handed.extend(handed)
        ads = adverts(self.teachers)  # none with one teacher: nothing to choose
        if choose(offers, at_home, state, rates(ads), self.crossover):
            if ads is None:  # the plan messages carry the single teacher's promise
                ads = [self.teachers[0].advertise()]
            offer_plans(offers, at_home, state, self.book, self.channel, self._rng)
            tally_offers(offers, state)
        log_visit(self.messages, offers, at_home.robots, reports, ads or [], state)

    def pick(self, robot: int, u: float) -> int:
        """The teacher a student picks with draw ``u`` (probability: ``trust * rate`` / sum)."""
        return int(pick_teacher(self.state.trust[robot], rates(adverts(self.teachers)), float(u)))

    def delivered(self, robots: np.ndarray, arrays: SwarmArrays) -> None:
        """Deliveries at home: update trust in the teachers the students followed, reset tallies."""
        deliveries(self.state, robots, arrays, self.tick)

    def mean_trust(self) -> np.ndarray:
        """Mean trust of the students in each teacher."""
        return self.state.trust.mean(axis=0)
