"""Whole ticks of a graph-world swarm in one compiled call: the school's phases and the tree.

:func:`run_ticks` plays ticks ``first .. stop - 1`` of one swarm on the compiled engine, each
tick as the phases of :func:`~edlc.experiment.loop._step` run them in Python, in the same order
and with the same arithmetic (the school's rules are the kernels of
:mod:`~edlc.teachers.school_kernels`, the robots' the tick kernel of
:mod:`~edlc.sim.rescue.kernels`):

1. **begin**: the robots' draws (``TickRandom``) and the school's (choice and acceptance) from
   their own numpy ``Generator`` (numba draws the same bits and advances the same state), the
   rewards cleared, and last tick's deliveries told to the teachers followed, in robot order
   (their earnings, :func:`~edlc.teachers.school_kernels.observe_earnings`);
2. **home visit** of the robots at home: their samples handed in (the teachers' promises noted,
   :func:`~edlc.teachers.school_kernels.note_reports`; the rows appended to the hand-in log, which
   the teachers learn from when the call returns: they read their samples only when they plan),
   the adverts (:func:`~edlc.teachers.school_kernels.advert_numbers`), the choice
   (:func:`~edlc.teachers.school_kernels.choose_offers`), the plans taken over a perfect channel
   and the offers counted;
3. **the tree** for every robot (:func:`~edlc.sim.rescue.kernels._rescue_tick`);
4. **deliveries**: trust judges the teachers of the robots that delivered
   (:func:`~edlc.teachers.school_kernels.deliver`);
5. **tallies** of the episode (:func:`~edlc.experiment.tally._tally`).

What it cannot do comes back to Python: a teacher's plan (the caller runs only ticks in which
no teacher plans: :meth:`~edlc.teachers.base.SteadyTeacher.quiet_ticks`), and room: the call
returns early, before a tick, when the sample buffer might overflow in it or the hand-in log
cannot take its visitors' samples; the caller makes room and calls again from there. The caller
(:mod:`~edlc.experiment.segments`) builds the arguments as plain tuples (numba dispatches them in
C) in the field order of the structs below, which the entry point rebuilds.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from edlc._jit import njit
from edlc.codes import Activity, MessageKind
from edlc.experiment.tally import Tallies, _tally
from edlc.sim.rescue import structs as S
from edlc.sim.rescue.kernels import _rescue_tick, rescue_tick_blocks
from edlc.teachers.school_kernels import (
    Follows,
    Observations,
    OfferColumns,
    Reports,
    Trust,
    advert_numbers,
    advert_rate,
    choose_offers,
    deliver,
    note_reports,
    observe_earnings,
    take_as_sent,
    tally_offers,
)

__all__ = [
    "DONE",
    "GROW_LOG",
    "GROW_SAMPLES",
    "RECORDS_FULL",
    "HandInLog",
    "SchoolArrays",
    "Tallies",
    "TeacherTerms",
    "TickRecords",
    "run_ticks",
]

Array = np.ndarray[Any, Any]

DONE, GROW_SAMPLES, GROW_LOG, RECORDS_FULL = 0, 1, 2, 3
"""Why :func:`run_ticks` returned: all ticks played; or before a tick that needs more room in
the sample buffer, in the hand-in log, or in the tick records (the caller writes them out)."""

_HOME = int(Activity.HOME)
_REPORT, _REQUEST, _PLAN = (
    int(MessageKind.REPORT),
    int(MessageKind.PLAN_REQUEST),
    int(MessageKind.PLAN),
)


class SchoolArrays(NamedTuple):
    """The school's state (:class:`~edlc.teachers.school_state.SchoolState`) and its scratch."""

    u: Array
    trust: Array
    used: Array
    promised: Array
    baseline: Array
    last_delivery: Array
    source: Array
    current: Array
    offered: Array
    accepted: Array
    promises: Array
    """``(P, 2)`` each plan slot's promised (reward, damage)."""
    where: Array
    owned: Array
    reports: Array
    """Scratch ``(N, T)``: the visitors' reports per teacher."""
    obs_robot: Array
    obs_teacher: Array
    obs_damage: Array
    obs_ticks: Array
    n_obs: Array
    """``(1,)`` how many observations of last tick's deliveries wait to be told (in and out)."""
    offer_robot: Array
    offer_teacher: Array
    offer_groups: Array
    offer_accepted: Array
    offer_entries: Array
    visitors: Array
    """Scratch ``(N,)`` int64: the robots at home."""
    trust_lo: float
    trust_hi: float
    baseline_rate: float
    crossover: bool
    report_all: bool
    min_rate: float


class TeacherTerms(NamedTuple):
    """What the school's adverts are made of, per teacher (read and written back by the caller)."""

    plan_reward: Array
    plan_damage: Array
    hops: Array
    epsilon: Array
    promise: Array
    reported: Array
    """int64 deliveries its students reported (the earnings; updated)."""
    mean_damage: Array
    mean_ticks: Array
    rates: Array
    """Scratch: each teacher's advertised rate per tick, floored."""
    expected_reward: Array
    """Scratch: each teacher's advertised reward per delivery (what a plan message carries)."""


class HandInLog(NamedTuple):
    """The samples handed in, in order, with the teacher whose decision each followed."""

    fill: Array
    """``(1,)`` rows written."""
    tick: Array
    src: Array
    dst: Array
    cost: Array
    failed: Array
    robot: Array
    owner: Array


class TickRecords(NamedTuple):
    """What each tick of a recorded run writes (``RunRecorder``), tick by tick (row ``k``).

    ``recording`` off: nothing is written. The per-robot rows are ``(W, N)``; the reward events
    and the messages are appended in order, tick ``k``'s from ``*_start[k]`` to
    ``*_start[k + 1]``, and so are the hand-in log's rows (``log_start``).
    """

    recording: bool
    filled: Array
    """``(1,)`` ticks recorded."""
    node: Array
    target: Array
    carrying: Array
    activity: Array
    reward: Array
    deciding: Array
    ev_start: Array
    ev_robot: Array
    ev_kind: Array
    ev_value: Array
    msg_start: Array
    msg_kind: Array
    msg_robot: Array
    msg_teacher: Array
    msg_entries: Array
    msg_samples: Array
    msg_accepted: Array
    msg_expected_reward: Array
    msg_epsilon: Array
    msg_groups: Array
    log_start: Array


@njit(inline="always")
def _trust(school):
    """The school's :class:`~edlc.teachers.school_kernels.Trust`."""
    return Trust(
        school.trust, school.baseline, school.used, school.promised, school.last_delivery,
        school.trust_lo, school.trust_hi, school.baseline_rate,
    )  # fmt: skip


@njit(inline="always")
def _offer_columns(school):
    """The school's :class:`~edlc.teachers.school_kernels.OfferColumns`."""
    return OfferColumns(
        school.offer_robot, school.offer_teacher, school.offer_groups, school.offer_accepted,
        school.offer_entries,
    )  # fmt: skip


@njit(inline="always")
def _fill(rng, u):
    """``rng.random(out=u)``: the same draws, in the same order (C order)."""
    flat = u.reshape(u.size)
    for k in range(flat.size):
        flat[k] = rng.random()


@njit(inline="always")
def _tell_teachers(school, terms):
    """Last tick's deliveries reach the teachers followed, in robot order (stable)."""
    n = school.n_obs[0]
    robot, teacher = school.obs_robot, school.obs_teacher
    damage, ticks = school.obs_damage, school.obs_ticks
    for j in range(1, n):  # (already in robot order when one call of `deliver` wrote them)
        r, t, d, k = robot[j], teacher[j], damage[j], ticks[j]
        i = j
        while i > 0 and robot[i - 1] > r:
            robot[i], teacher[i], damage[i], ticks[i] = (
                robot[i - 1], teacher[i - 1], damage[i - 1], ticks[i - 1],
            )  # fmt: skip
            i -= 1
        robot[i], teacher[i], damage[i], ticks[i] = r, t, d, k
    for j in range(n):
        t = teacher[j]
        terms.reported[t], terms.mean_damage[t], terms.mean_ticks[t] = observe_earnings(
            terms.reported[t], terms.mean_damage[t], terms.mean_ticks[t],
            float(damage[j]), float(ticks[j]),
        )  # fmt: skip
    school.n_obs[0] = 0


@njit(inline="always")
def _hand_in(n_home, robots, samples, school, log):
    """The visitors' samples into the log, robot by robot in time order; promises noted."""
    start = log.fill[0]
    w = start
    visitors = school.visitors
    reports = school.reports[:n_home]
    reports[:] = 0
    for v in range(n_home):
        r = visitors[v]
        for j in range(samples.filled[r]):
            log.tick[w] = samples.tick[r, j]
            log.src[w] = samples.src[r, j]
            log.dst[w] = samples.dst[r, j]
            log.cost[w] = samples.cost[r, j]
            log.failed[w] = samples.failed[r, j]
            log.robot[w] = r
            log.owner[w] = samples.teacher[r, j]
            w += 1
        samples.filled[r] = 0
    if w == start:
        return
    log.fill[0] = w
    note_reports(
        visitors[:n_home], log.robot[start:w], log.owner[start:w],
        Follows(robots.teacher, robots.plan, school.source), school.promises, _trust(school),
        school.report_all, Reports(school.where, reports, school.owned),
    )  # fmt: skip


@njit(inline="always")
def _offers(n_home, robots, plans, school, terms):
    """The visitors choose teachers by trust x rate and take the plans they accept."""
    n_t = terms.rates.size
    for t in range(n_t):  # (one teacher: no choice, but its plan messages carry its advert)
        reward, _, ticks = advert_numbers(
            terms.plan_reward[t], terms.plan_damage[t], terms.hops[t], terms.epsilon[t],
            terms.promise[t], terms.reported[t], terms.mean_damage[t], terms.mean_ticks[t],
        )  # fmt: skip
        terms.expected_reward[t] = reward
        rate = advert_rate(reward, ticks)
        terms.rates[t] = rate if (rate != rate or rate > school.min_rate) else school.min_rate
    if n_t == 1:
        terms.rates[0] = 1.0
    follows = Follows(robots.teacher, robots.plan, school.source)
    offers = _offer_columns(school)
    n = choose_offers(
        school.visitors[:n_home], school.u, school.trust, terms.rates, follows, school.current,
        school.crossover, offers,
    )  # fmt: skip
    if n == 0:
        return 0
    _, n_targets, n_nodes = plans.tables.shape
    take_as_sent(n, offers, school.current, n_targets, n_nodes, follows)
    tally_offers(n, school.offer_teacher, school.offer_accepted, school.offered, school.accepted)
    return n


@njit(inline="always")
def _message(records, m, row):
    """Write message ``m`` of the records; return ``m + 1``.

    ``row``: ``(kind, robot, teacher, samples, entries, accepted, expected_reward, epsilon,
    groups)``.
    """
    kind, robot, teacher, samples, entries, accepted, reward, epsilon, groups = row
    records.msg_kind[m] = kind
    records.msg_robot[m] = robot
    records.msg_teacher[m] = teacher
    records.msg_samples[m] = samples
    records.msg_entries[m] = entries
    records.msg_accepted[m] = accepted
    records.msg_expected_reward[m] = reward
    records.msg_epsilon[m] = epsilon
    records.msg_groups[m] = groups
    return m + 1


@njit(inline="always")
def _log_visit(n_home, n_offers, school, terms, plans, records, m):
    """The visit's messages: per robot its reports (by teacher), then each offer's two."""
    reports, visitors = school.reports, school.visitors
    j = 0
    for p in range(n_home):
        r = visitors[p]
        for t in range(reports.shape[1]):
            if reports[p, t] != 0:
                m = _message(records, m, (_REPORT, r, t, reports[p, t], 0, False, 0.0, 0.0, 0))
        while j < n_offers and school.offer_robot[j] == r:
            t, groups = school.offer_teacher[j], school.offer_groups[j]
            m = _message(records, m, (_REQUEST, r, t, 0, 0, False, 0.0, 0.0, groups))
            m = _message(
                records, m,
                (_PLAN, r, t, 0, school.offer_entries[j], school.offer_accepted[j],
                 terms.expected_reward[t], plans.live_epsilon[t], groups),
            )  # fmt: skip
            j += 1
    return m


@njit(inline="always")
def _record_rows(k, robots, events, n_ev, tallies, records):
    """Tick ``k``'s per-robot rows and reward events."""
    records.node[k] = robots.node
    records.target[k] = robots.target
    records.carrying[k] = robots.carrying
    records.activity[k] = robots.activity
    records.reward[k] = robots.reward
    records.deciding[k] = tallies.deciding
    e = records.ev_start[k]
    for j in range(n_ev):
        records.ev_robot[e + j] = events.robot[j]
        records.ev_kind[e + j] = events.kind[j]
        records.ev_value[e + j] = events.value[j]
    records.ev_start[k + 1] = e + n_ev


@njit
def _run_ticks(span, rngs, tree, school, terms, log, tallies, records):
    first, stop, per_robot, parallel = span
    robot_rng, robot_u, school_rng = rngs
    robots, world, plans, rules, samples, events, scratch, blocks = tree
    n = robots.node.shape[0]
    home = world.home
    log_room = log.tick.shape[0]
    capacity = samples.tick.shape[1]
    for tick in range(first, stop):
        # -- room for this tick (else back to the caller, which grows it) --------------------
        most = 0
        handed = 0  # what this tick's visitors hand in (they are the robots at home now)
        for i in range(n):
            if samples.filled[i] > most:
                most = samples.filled[i]
            if robots.node[i] == home:
                handed += samples.filled[i]
        if most + per_robot > capacity:
            return tick, GROW_SAMPLES
        if log.fill[0] + handed > log_room:
            return tick, GROW_LOG
        k = records.filled[0]
        if records.recording and (
            k == records.node.shape[0]
            or records.ev_start[k] + n * per_robot > records.ev_robot.shape[0]
            or records.msg_start[k] + n * (terms.rates.size + 2 * 2) > records.msg_kind.shape[0]
        ):
            return tick, RECORDS_FULL
        # -- begin: draws, rewards cleared, last tick's deliveries told ---------------------
        _fill(robot_rng, robot_u)
        robots.reward[:] = 0.0
        _fill(school_rng, school.u)
        _tell_teachers(school, terms)
        # -- the school's part of the home branch ----------------------------------------
        n_home = 0
        for i in range(n):
            if robots.node[i] == home:
                school.visitors[n_home] = i
                n_home += 1
                robots.activity[i] = _HOME
        if records.recording:
            records.log_start[k] = log.fill[0]
        m = records.msg_start[k] if records.recording else 0
        if n_home:
            _hand_in(n_home, robots, samples, school, log)
            n_offers = _offers(n_home, robots, plans, school, terms)
            if records.recording:
                m = _log_visit(n_home, n_offers, school, terms, plans, records, m)
        # -- the tree, then the deliveries' judgement and the tallies -----------------------
        if parallel:
            n_ev, n_dropped = rescue_tick_blocks(
                robots, S.Tick(tick, robot_u), world, plans, rules, samples, events, scratch,
                blocks,
            )  # fmt: skip
        else:
            n_ev, n_dropped = _rescue_tick(
                robots, S.Tick(tick, robot_u), world, plans, rules, samples, events, scratch
            )
        if n_dropped:
            school.n_obs[0] = deliver(
                scratch.dropped[:n_dropped], robots.delivered, robots.damage, tick,
                _trust(school),
                Observations(school.obs_robot, school.obs_teacher, school.obs_damage,
                             school.obs_ticks),
            )  # fmt: skip
        _tally(
            robots.teacher, robots.target, robots.reward,
            (events.robot[:n_ev], events.kind[:n_ev]), tallies,
        )  # fmt: skip
        if records.recording:
            _record_rows(k, robots, events, n_ev, tallies, records)
            records.msg_start[k + 1] = m
            records.log_start[k + 1] = log.fill[0]
            records.filled[0] = k + 1
    return stop, DONE


@njit
def run_ticks(span, rngs, tree, school, terms, log, tallies, records):
    """Play ticks ``span[0] .. span[1] - 1`` of one swarm; ``(next tick, why it returned)``.

    Args:
        span: ``(first, stop, per_robot, parallel)``: the ticks, the most samples (and reward
            events) one robot makes in a tick (:func:`~edlc.sim.rescue.kernels.
            max_events_per_robot`), and whether the tree runs in blocks on numba's threads
            (:func:`~edlc.sim.rescue.kernels.rescue_tick_blocks`: the same results).
        rngs: ``(robots' Generator, their draws (5, N), the school's Generator)``.
        tree: The tick kernel's structs as plain tuples: ``Robots, WorldGraph, Plans, Rules,
            SampleLog, Events, Scratch, Blocks`` (:mod:`~edlc.sim.rescue.structs`).
        school: :class:`SchoolArrays` (a plain tuple, as the next three).
        terms: :class:`TeacherTerms`.
        log: :class:`HandInLog`.
        tallies: :class:`Tallies`.
        records: :class:`TickRecords`.

    Returns:
        The next tick to play (``span[1]`` when done) and :data:`DONE`, :data:`GROW_SAMPLES`,
        :data:`GROW_LOG` or :data:`RECORDS_FULL`.
    """
    robots, world, plans, rules, samples, events, scratch, blocks = tree
    return _run_ticks(
        span, rngs,
        (S.Robots(*robots), S.WorldGraph(*world), S.Plans(*plans), S.Rules(*rules),
         S.SampleLog(*samples), S.Events(*events), S.Scratch(*scratch), S.Blocks(*blocks)),
        SchoolArrays(*school), TeacherTerms(*terms), HandInLog(*log), Tallies(*tallies),
        TickRecords(*records),
    )  # fmt: skip
