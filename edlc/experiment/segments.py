"""Runs of ticks with no Python in them: the common path of an unrecorded graph-world run.

:class:`TickSegments` plays an episode's ticks of one swarm in as few calls of the compiled
:func:`~edlc.experiment.tick_kernel.run_ticks` as it can: one call runs every tick until a
teacher may plan (``dp-black`` every 10 ticks, :meth:`~edlc.teachers.base.SteadyTeacher.
quiet_ticks`) or the episode ends. Python acts only there: the teachers begin the first tick
(a plan is published as :meth:`~edlc.teachers.school.School.begin_tick` publishes it), and after
the call they learn the samples handed in (:meth:`~edlc.teachers.base.Teacher.learn`, in the
order they came), get their students' earnings back and count the ticks they did not see. The
results are those of :meth:`~edlc.experiment.loop.Simulation._tick` tick by tick, bit for bit
(``tests/experiment/test_segments.py`` compares whole runs and every piece of state).

:func:`segments_for` says which runs can take it: every swarm on the compiled graph engine, over
a perfect channel, with built-in teachers (:class:`~edlc.teachers.base.SteadyTeacher`) that no two
swarms share; and the run unrecorded, with no hook at every tick (a fork) and no trace. The
others play tick by tick.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from edlc.experiment.tick_kernel import DONE, GROW_LOG, GROW_SAMPLES, run_ticks
from edlc.sim.rescue.compiled import CompiledRescue
from edlc.sim.rescue.samples import Samples
from edlc.teachers.base import SteadyTeacher
from edlc.teachers.offers import MIN_RATE
from edlc.teachers.school_state import BASELINE_RATE, TRUST_RANGE

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.experiment.parts import Swarm

__all__ = ["TickSegments", "segments_for", "why_not_segments"]


def why_not_segments(swarms: list[Swarm]) -> str | None:
    """Why these swarms cannot play in segments (``None``: they can)."""
    seen: set[int] = set()
    for swarm in swarms:
        school = swarm.school
        if type(swarm.ticker) is not CompiledRescue or not swarm.ticker.jit:
            return f"swarm {swarm.index} is not on the compiled graph engine"
        if swarm.tracer is not None:
            return "the run records /xbt/trace"
        if not school.channel.perfect:
            return f"swarm {swarm.index}'s channel is not perfect"
        for teacher in school.teachers:
            if not isinstance(teacher, SteadyTeacher):
                return f"teacher {teacher.name!r} is not a built-in teacher"
            if id(teacher) in seen:
                return f"teacher {teacher.name!r} teaches two swarms"
            seen.add(id(teacher))
    return None


def segments_for(swarms: list[Swarm]) -> list[TickSegments] | None:
    """One :class:`TickSegments` per swarm, or ``None`` if they must play tick by tick."""
    if why_not_segments(swarms) is not None:
        return None
    return [TickSegments(swarm) for swarm in swarms]


class TickSegments:
    """The ticks of one swarm in compiled segments (see the module).

    Args:
        swarm: A swarm that :func:`why_not_segments` accepts.
    """

    def __init__(self, swarm: Swarm) -> None:
        self.swarm = swarm
        school, robots = swarm.school, swarm.robots
        n, n_t = robots.n_robots, len(school.teachers)
        self.teachers: list[SteadyTeacher] = list(school.teachers)
        self._reports = np.zeros((n, n_t), np.int64)
        self._visitors = np.zeros(n, np.int64)
        self._n_obs = np.zeros(1, np.int64)
        self._deciding = np.zeros(n, np.int32)
        self._terms = (
            np.zeros(n_t), np.zeros(n_t), np.zeros(n_t), np.zeros(n_t), np.ones(n_t),
            np.zeros(n_t, np.int64), np.zeros(n_t), np.zeros(n_t), np.zeros(n_t),
        )  # fmt: skip
        self._log_fill = np.zeros(1, np.int64)
        self._log = self._log_arrays(1024)

    @staticmethod
    def _log_arrays(room: int) -> tuple[np.ndarray, ...]:
        return (
            np.zeros(room, np.int64), np.zeros(room, np.int32), np.zeros(room, np.int32),
            np.zeros(room), np.zeros(room, bool), np.zeros(room, np.int32),
            np.zeros(room, np.int32),
        )  # fmt: skip

    def play(self, first: int, stop: int) -> int:
        """Play ticks from ``first`` until a teacher may plan or ``stop``; the next tick."""
        school = self.swarm.school
        for t, teacher in enumerate(self.teachers):  # the first tick's begin (may plan)
            if teacher.begin_tick():
                school.publish(t)
        quiet = min(teacher.quiet_ticks() for teacher in self.teachers)
        end = min(stop, first + 1 + quiet)
        self._load_terms()
        tick = first
        while tick < end:
            tick, why = self._call(tick, end)
            if why == GROW_SAMPLES:
                samples = self.swarm.robots.samples
                samples.grow(2 * samples.capacity)
            elif why == GROW_LOG:  # the teachers learn what it holds; then twice the room
                self._learn()
                held = int(self.swarm.robots.samples.count.sum())
                self._log = self._log_arrays(2 * max(held, self._log[0].size))
            else:
                assert why == DONE
        for teacher in self.teachers:
            teacher.skip_ticks(end - first - 1)
        self._settle(end - 1)
        return end

    def _load_terms(self) -> None:
        """The teachers' advert inputs and earnings into :attr:`_terms`."""
        reward, damage, hops, epsilon, promise, count, mean_damage, mean_ticks, _ = self._terms
        for t, teacher in enumerate(self.teachers):
            plan, eps, factor = teacher.advert_inputs()
            advertiser = teacher.advertiser
            earnings = advertiser.earnings
            reward[t], damage[t] = plan.expected_reward, plan.expected_damage
            hops[t], epsilon[t], promise[t] = advertiser.hops(plan), eps, factor
            count[t], mean_damage[t], mean_ticks[t] = (
                earnings.count, earnings.damage, earnings.ticks,
            )  # fmt: skip

    def _call(self, tick: int, end: int) -> tuple[int, int]:
        swarm = self.swarm
        robots, school = swarm.robots, swarm.school
        state, offers, book = school.state, school.offers, school.book
        a, world, s = robots.arrays, robots.world, robots.samples
        graph = world.graph
        events, scratch, per_robot = swarm.ticker.buffers(graph)  # type: ignore[attr-defined]
        observed = state.observed
        obs = state.obs
        for j, (r, t, damage, ticks) in enumerate(observed):
            obs[0][j], obs[1][j], obs[2][j], obs[3][j] = r, t, damage, ticks
        self._n_obs[0] = len(observed)
        observed.clear()
        lo, hi = TRUST_RANGE
        next_tick, why = run_ticks(
            (tick, end, per_robot),
            (robots.random._rng, robots.random.u, school._rng),
            (
                (a.node, a.target, a.carrying, a.teacher, a.plan, a.activity, a.reward,
                 a.delivered, a.damage, a.recent),
                (int(graph.home), world.site_mask, world.targets, graph.indptr, graph.indices,
                 graph.cost),
                (book.tables, np.zeros((0, 0, 0)), state.live_epsilon),
                (float(robots.locate_p), float(robots.pickup_reward),
                 float(robots.dropoff_reward), float(robots.retarget_p),
                 float(robots.failure_penalty), bool(robots.explore),
                 bool(robots.random_fallback), bool(robots.loop_guard)),
                (s.count, s.tick, s.src, s.dst, s.cost, s.failed, s.teacher),
                tuple(events),
                tuple(scratch),
            ),
            (
                state.u, state.trust, state.used, state.promised, state.baseline,
                state.last_delivery, state.source, state.current, state.offered, state.accepted,
                book.promises, state.where, state.owned, self._reports, *obs, self._n_obs,
                offers.robot, offers.teacher, offers.groups, offers.accepted, offers.entries,
                self._visitors, float(lo), float(hi), float(BASELINE_RATE),
                bool(school.crossover), bool(school.report_all), float(MIN_RATE),
            ),
            self._terms,
            (self._log_fill, *self._log),
            (swarm.ep_reward, swarm.ep_deliveries, swarm.ep_failures, swarm.tally_scratch,
             self._deciding),
        )  # fmt: skip
        n = int(self._n_obs[0])
        observed.extend(zip(*(column[:n].tolist() for column in obs), strict=True))
        return int(next_tick), int(why)

    def _learn(self) -> None:
        """The teachers learn the samples handed in since the last time, in the order they came."""
        n = int(self._log_fill[0])
        if n == 0:
            return
        tick, src, dst, cost, failed, robot, owner = (column[:n] for column in self._log)
        everything = Samples(src.copy(), dst.copy(), cost.copy(), failed.copy(), robot.copy(),
                             tick.copy())  # fmt: skip
        for t, teacher in enumerate(self.teachers):
            if self.swarm.school.report_all:
                teacher.learn(everything)
            else:
                mine = owner == t
                if mine.any():
                    teacher.learn(everything if mine.all() else everything.select(mine))
        self._log_fill[0] = 0

    def _settle(self, last: int) -> None:
        """After a segment: the teachers' samples and earnings, the swarm's tick as Python's."""
        self._learn()
        count, mean_damage, mean_ticks = self._terms[5:8]
        for t, teacher in enumerate(self.teachers):
            earnings = teacher.advertiser.earnings
            earnings.count = int(count[t])
            earnings.damage, earnings.ticks = float(mean_damage[t]), float(mean_ticks[t])
        swarm = self.swarm
        swarm.robots.tick = last
        swarm.robots.events.clear()
        school = swarm.school
        school.tick = last
        school.messages.clear()
        school.handed.clear()
