"""The school's state as arrays, and the phases that keep it: hand-in, deliveries and trust.

:class:`SchoolState` holds what the school knows of its students and teachers between ticks (whom
each student followed, with what promises, its trust and baseline, its last delivery; each
teacher's current plan slot and exploration rate; the episode's offer tallies), all as arrays. The
phases are functions of it, named like the protocol's steps: :func:`hand_in` (the samples reach
their teachers), :func:`deliveries` (trust judges the teachers followed) and :func:`tell_teachers`
(the deliveries reach the teachers at the next tick). The rules: ``docs/teachers.md`` (the school).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from edlc.sim.rescue.arrays import GROUPS
from edlc.teachers.school_kernels import deliver, note_reports

if TYPE_CHECKING:  # pragma: no cover - typing only
    from collections.abc import Sequence

    from edlc.sim.graph import NavGraph
    from edlc.sim.rescue.arrays import SwarmArrays
    from edlc.sim.rescue.samples import Samples
    from edlc.teachers.plan_book import PlanBook

__all__ = [
    "BASELINE_RATE",
    "TRUST_RANGE",
    "SchoolState",
    "Visit",
    "deliveries",
    "hand_in",
    "tell_teachers",
]

TRUST_RANGE = (1e-3, 1e3)
BASELINE_RATE = 0.3
"""Rate of the running mean of a student's log trust factors (its own baseline)."""

Observation = tuple[int, int, float, int]
"""A delivery to tell a teacher: (robot, teacher, damage, ticks since the robot's last one)."""


class Visit(NamedTuple):
    """Robots at home and what they bring (the arguments of :meth:`School.visit`)."""

    robots: np.ndarray
    """int64 the visiting robots, in order."""
    samples: Samples
    """Their samples since the last visit (robot by robot, in time order)."""
    owner: np.ndarray
    """The teacher whose decision each sample followed."""
    arrays: SwarmArrays
    """The swarm's arrays (``plan`` and ``teacher`` are updated)."""
    graph: NavGraph
    """The true graph (the channel repairs a partial table against it)."""


@dataclass(eq=False)
class SchoolState:
    """What a school keeps between ticks, for ``N`` students and ``T`` teachers (all arrays).

    Build one with :meth:`empty`. Teacher index ``-1`` means "no teacher".
    """

    current: np.ndarray
    """int32 ``(T,)`` each teacher's current plan slot in the plan book."""
    live_epsilon: np.ndarray
    """float64 ``(T + 1,)`` each teacher's exploration rate now, then 0 (index -1: no teacher)."""
    source: np.ndarray
    """int32 ``(N, GROUPS)`` the teacher's slot each group's copy came from (-1: none)."""
    trust: np.ndarray
    """float64 ``(N, T)`` each student's trust in each teacher."""
    used: np.ndarray
    """bool ``(N, T)`` the teachers each student followed since its last delivery."""
    promised: np.ndarray
    """float64 ``(N, T, 2)`` what they promised for one delivery: (reward, damage)."""
    baseline: np.ndarray
    """float64 ``(N,)`` running mean of each student's log trust factors (``nan``: none yet)."""
    last_delivery: np.ndarray
    """int64 ``(N,)`` tick of each student's last delivery."""
    offered: np.ndarray
    """int64 ``(T,)`` plans each teacher offered this episode."""
    accepted: np.ndarray
    """int64 ``(T,)`` and how many of them were accepted."""
    u: np.ndarray
    """float64 ``(1 + GROUPS, N)`` this tick's draws (row 0: acceptance, row ``1 + g``: choice)."""
    observed: list[Observation]
    """Last tick's deliveries, for the teachers followed (told at the start of the next tick)."""
    where: np.ndarray
    """Scratch: int64 ``(N,)`` all -1 (a robot's position among the visitors)."""
    owned: np.ndarray
    """Scratch: int64 ``(T,)`` samples per teacher of a visit."""
    obs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    """Scratch: room for the observations of a tick's deliveries (robot, teacher, damage, ticks:
    :class:`~edlc.teachers.school_kernels.Observations`, as a plain tuple)."""

    def trust_state(self) -> tuple[Any, ...]:
        """The kernels' :class:`~edlc.teachers.school_kernels.Trust`, as a plain tuple.

        (A tuple display, not the NamedTuple: numba types a plain tuple in C, at every visit.)
        """
        lo, hi = TRUST_RANGE
        return (self.trust, self.baseline, self.used, self.promised, self.last_delivery, lo, hi,
                BASELINE_RATE)  # fmt: skip

    @classmethod
    def empty(cls, n_students: int, n_teachers: int, base_trust: float) -> SchoolState:
        """A school's state before any plan, visit or delivery."""
        room = n_students * max(GROUPS, n_teachers)
        return cls(
            current=np.full(n_teachers, -1, np.int32),
            live_epsilon=np.zeros(n_teachers + 1, np.float64),
            source=np.full((n_students, GROUPS), -1, np.int32),
            trust=np.full((n_students, n_teachers), float(base_trust)),
            used=np.zeros((n_students, n_teachers), bool),
            promised=np.zeros((n_students, n_teachers, 2), np.float64),
            baseline=np.full(n_students, np.nan),
            last_delivery=np.zeros(n_students, np.int64),
            offered=np.zeros(n_teachers, np.int64),
            accepted=np.zeros(n_teachers, np.int64),
            u=np.zeros((1 + GROUPS, n_students)),
            observed=[],
            where=np.full(n_students, -1, np.int64),
            owned=np.zeros(n_teachers, np.int64),
            obs=(
                np.zeros(room, np.int64),
                np.zeros(room, np.int64),
                np.zeros(room, np.float64),
                np.zeros(room, np.int64),
            ),
        )


def hand_in(
    state: SchoolState, visit: Visit, teachers: Sequence[Any], book: PlanBook, report_all: bool
) -> tuple[np.ndarray, list[tuple[int, Samples]]]:
    """Hand the visitors' samples to their teachers (with ``report_all``: to every teacher).

    First note whose decisions they followed, with that plan's promises: the trust update at a
    delivery (after the visit of the same tick) must judge the plans the trip was made with, not
    those the student takes now.

    Returns:
        ``(reports, handed)``: int64 ``(len(robots), T)`` how many samples each visitor reported
        to each teacher, and the ``(teacher, samples)`` each teacher learned from.
    """
    robots, samples, owner, arrays = visit.robots, visit.samples, visit.owner, visit.arrays
    reports = np.zeros((robots.size, len(teachers)), np.int64)
    handed: list[tuple[int, Samples]] = []
    if not len(samples):
        return reports, handed
    note_reports(
        robots, samples.robot, np.asarray(owner, np.int32),
        (arrays.teacher, arrays.plan, state.source), book.promises, state.trust_state(),
        report_all, (state.where, reports, state.owned),
    )  # fmt: skip
    for t, (teacher, count) in enumerate(zip(teachers, state.owned.tolist(), strict=True)):
        if count == 0:
            continue
        batch = samples if count == len(samples) else samples.select(owner == t)
        teacher.learn(batch)
        handed.append((t, batch))
    return reports, handed


def deliveries(state: SchoolState, robots: np.ndarray, arrays: SwarmArrays, tick: int) -> None:
    """Judge the teachers each delivering student followed (trust); reset its tallies.

    What each followed teacher is to hear (:func:`tell_teachers`) goes to ``state.observed``.
    """
    if robots.size == 0:
        return
    n = deliver(
        np.asarray(robots, np.int64), arrays.delivered, arrays.damage, tick, state.trust_state(),
        state.obs,
    )  # fmt: skip
    if n:
        state.observed.extend(zip(*(column[:n].tolist() for column in state.obs), strict=True))


def tell_teachers(state: SchoolState, teachers: Sequence[Any]) -> None:
    """Last tick's deliveries reach the teachers followed, in robot order.

    So within a tick every student sees the same advertisements, whatever order the engine
    ticked the robots in.
    """
    for _, t, damage, ticks in sorted(state.observed, key=lambda o: o[0]):
        teachers[t].observe_delivery(damage, ticks)
    state.observed.clear()
