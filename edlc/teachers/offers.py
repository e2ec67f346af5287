"""The offers of a visit: adverts, the choice of a teacher, plans through the channel, the log.

The phases, in the order :meth:`School.visit` runs them after the hand-in: :func:`adverts` and
:func:`rates` (what each teacher promises per tick now), :func:`choose` (each visitor picks a
teacher by ``trust * rate``, per decision group with crossover, and asks for the plans it does not
hold), :func:`offer_plans` (the plans pass the channel and are taken where accepted),
:func:`tally_offers` and :func:`log_visit` (the visit's messages, in order). The offers are the
columns of :class:`Offers`. The rules: ``docs/teachers.md`` (the school).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from edlc.sim.rescue.arrays import GROUPS
from edlc.teachers.messages import MessageKind, MessageLog
from edlc.teachers.plan_book import group_rows
from edlc.teachers.school_kernels import choose_offers, take_as_sent
from edlc.teachers.school_kernels import tally_offers as count_offers

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.teachers.advert import Advert
    from edlc.teachers.channel import Channel
    from edlc.teachers.plan_book import PlanBook
    from edlc.teachers.school_state import SchoolState, Visit

__all__ = [
    "MIN_RATE",
    "Offers",
    "adverts",
    "choose",
    "log_visit",
    "offer_plans",
    "rates",
    "tally_offers",
]

MIN_RATE = 1e-6
"""Weight floor of a teacher whose advertisement promises nothing (no site reachable)."""


class Offers:
    """The plan offers of one visit as columns; the first :attr:`n` are the visit's.

    Args:
        room: Room for the offers of every student (``N * max(GROUPS, T)``).
        group_nodes: XBT node id of each decision group (the ``node`` of the messages).
    """

    def __init__(self, room: int, group_nodes: Sequence[str]) -> None:
        self.n = 0
        self.robot = np.zeros(room, np.int64)
        self.teacher = np.zeros(room, np.int64)
        self.groups = np.zeros(room, np.int64)  # bit mask of the decision groups asked for
        self.accepted = np.zeros(room, np.bool_)
        # What the plan message carried: table entries, of them corrupted, and dropped.
        self.entries = np.zeros(room, np.int64)
        self.corrupted = np.zeros(room, np.int64)
        self.dropped = np.zeros(room, np.int64)
        # The ``node`` of a message, per bit mask of the groups asked for.
        self.asked_nodes = [
            ",".join(group_nodes[g] for g in range(GROUPS) if mask >> g & 1)
            for mask in range(1 << GROUPS)
        ]

    def columns(self) -> tuple[np.ndarray, ...]:
        """The kernels' :class:`~edlc.teachers.school_kernels.OfferColumns`, as a plain tuple."""
        return (self.robot, self.teacher, self.groups, self.accepted, self.entries)


def adverts(teachers: Sequence[Any]) -> list[Advert] | None:
    """Every teacher's advertisement now; ``None`` with a single teacher (nothing to choose)."""
    return None if len(teachers) == 1 else [teacher.advertise() for teacher in teachers]


def rates(ads: list[Advert] | None) -> np.ndarray:
    """The weights of the choice: each advertised reward per tick, floored ([1]: one teacher)."""
    if ads is None:
        return np.ones(1)
    return np.maximum(np.array([a.rate for a in ads], np.float64), MIN_RATE)


def choose(
    offers: Offers, visit: Visit, state: SchoolState, weights: np.ndarray, crossover: bool
) -> int:
    """Each visitor picks a teacher (per decision group with crossover) and asks for its plan.

    The offers are written in robot order (then by the first group asked), each accepted with
    probability ``min(1, trust)`` (always with one teacher). Returns their number.
    """
    arrays = visit.arrays
    offers.n = choose_offers(
        visit.robots, state.u, state.trust, weights, (arrays.teacher, arrays.plan, state.source),
        state.current, crossover, offers.columns(),
    )  # fmt: skip
    return offers.n


def offer_plans(
    offers: Offers,
    visit: Visit,
    state: SchoolState,
    book: PlanBook,
    channel: Channel,
    rng: np.random.Generator,
) -> None:
    """Send each offered plan through the channel; the student takes it where it accepted.

    Over a perfect channel every offer at once (the teachers' current slots, shared); otherwise
    one by one, each accepted plan drawing its own noise into a slot of its own.
    """
    if channel.perfect:
        _take_as_sent(offers, visit, state, book)
        return
    n, arrays = offers.n, visit.arrays
    robots, teachers = offers.robot[:n].tolist(), offers.teacher[:n].tolist()
    masks, accepts = offers.groups[:n].tolist(), offers.accepted[:n].tolist()
    for j, (r, t, mask, accepted) in enumerate(zip(robots, teachers, masks, accepts, strict=True)):
        groups = [g for g in range(GROUPS) if mask >> g & 1]
        slot = int(state.current[t])
        plan = book.plans[slot]
        n_targets, n_nodes = plan.next_hop.shape
        offers.entries[j] = sum(group_rows(g, n_targets).size for g in groups) * n_nodes
        corrupted = dropped = 0
        if accepted:
            rows = np.concatenate([group_rows(g, n_targets) for g in groups])
            held = [int(arrays.plan[r, g]) for g in groups]
            previous = book.held_rows(held, groups, plan.next_hop.shape)
            received, corrupted, dropped = channel.transmit(
                plan.next_hop[rows], previous, visit.graph, rng
            )
            table = plan.next_hop.copy()
            table[rows] = received
            new_slot = book.add(plan.replace(next_hop=table))
            for g in groups:
                arrays.plan[r, g] = new_slot
                arrays.teacher[r, g] = t
                state.source[r, g] = slot
        offers.corrupted[j] = corrupted
        offers.dropped[j] = dropped


def _take_as_sent(offers: Offers, visit: Visit, state: SchoolState, book: PlanBook) -> None:
    """:func:`offer_plans` over a perfect channel: the current slots taken as they are."""
    arrays = visit.arrays
    _, n_targets, n_nodes = book.tables.shape  # (every slot's table has the graph's shape)
    take_as_sent(
        offers.n, offers.columns(), state.current, n_targets, n_nodes,
        (arrays.teacher, arrays.plan, state.source),
    )  # fmt: skip
    offers.corrupted[: offers.n] = 0
    offers.dropped[: offers.n] = 0


def tally_offers(offers: Offers, state: SchoolState) -> None:
    """Count the visit's offers and acceptances per teacher (the episode's tallies)."""
    count_offers(offers.n, offers.teacher, offers.accepted, state.offered, state.accepted)


def log_visit(
    log: MessageLog,
    offers: Offers,
    robots: np.ndarray,
    reports: np.ndarray,
    ads: Sequence[Advert],
    state: SchoolState,
) -> None:
    """Log the visit's messages: per robot its reports (by teacher), then each offer's two.

    Each offer is a request and a plan message, in the order of the offers.

    Args:
        log: The tick's messages (appended to).
        offers: The visit's offers, sent (:func:`offer_plans`).
        robots: int64 the visiting robots, in order.
        reports: int64 ``(len(robots), T)`` how many samples each reported to each teacher.
        ads: Each teacher's advertisement (read only with offers).
        state: The school's state (the teachers' exploration rates; its ``where`` scratch).
    """
    at, reported_to = np.nonzero(reports)  # (robot position, teacher), in message order
    n, n_reports = offers.n, at.size
    if n == 0:  # the common case: reports only, in robot order
        log.extend(
            MessageKind.REPORT, robots[at].tolist(), reported_to.tolist(),
            reports[at, reported_to].tolist(),
        )  # fmt: skip
        return
    robot, teacher = offers.robot[:n], offers.teacher[:n]
    where = state.where
    where[robots] = np.arange(robots.size)
    position = where[robot]
    where[robots] = -1
    n_t = reports.shape[1]
    # Order: by robot position, reports (by teacher) before offers (in order).
    key = np.concatenate([at * (n_t + 2 * n) + reported_to,
                          np.repeat(position * (n_t + 2 * n) + n_t + 2 * np.arange(n), 2)
                          + np.tile([0, 1], n)])  # fmt: skip
    order = np.argsort(key, kind="stable").tolist()

    def column(report: list, request: list, plan: list) -> list:
        values = report + [v for pair in zip(request, plan, strict=True) for v in pair]
        return [values[i] for i in order]

    zero_reports, zero_offers, empty = [0] * n_reports, [0] * n, [0.0] * n
    node = [offers.asked_nodes[m] for m in offers.groups[:n].tolist()]
    log.extend_columns(
        kind=column([int(MessageKind.REPORT)] * n_reports, [int(MessageKind.PLAN_REQUEST)] * n,
                    [int(MessageKind.PLAN)] * n),
        robot=column(robots[at].tolist(), robot.tolist(), robot.tolist()),
        teacher=column(reported_to.tolist(), teacher.tolist(), teacher.tolist()),
        entries=column(zero_reports, zero_offers, offers.entries[:n].tolist()),
        corrupted=column(zero_reports, zero_offers, offers.corrupted[:n].tolist()),
        dropped=column(zero_reports, zero_offers, offers.dropped[:n].tolist()),
        expected_reward=column([0.0] * n_reports, empty,
                               [float(ads[t].expected_reward) for t in teacher.tolist()]),
        epsilon=column([0.0] * n_reports, empty, state.live_epsilon[teacher].tolist()),
        samples=column(reports[at, reported_to].tolist(), zero_offers, zero_offers),
        accepted=column([False] * n_reports, [False] * n, offers.accepted[:n].tolist()),
        node=column([""] * n_reports, node, node),
    )  # fmt: skip
