"""The school's per-student loops as compiled kernels: choosing teachers, offers, trust.

The school's phases (:mod:`~edlc.teachers.school_state`, :mod:`~edlc.teachers.offers`) keep the
protocol (who reports to whom, the messages, the plan book, the channel); the loops over visiting
and delivering students are here, as numba kernels (:mod:`edlc._jit`; plain Python under
``EDLC_NO_JIT=1``), with the arithmetic of the school's rules written once, in the order the rules
state it:

* :func:`choose_offers`: each visiting student picks a teacher (per decision group with
  crossover) with probability proportional to ``trust * rate``, asks for the plans it does not
  hold, and accepts each offer with probability ``min(1, trust)``.
* :func:`deliver`: the trust update of each delivering student (``docs/teachers.md``), with
  :func:`log` and :func:`exp` of :mod:`edlc.portable_math` compiled: the same operations in the
  same order, so the same bits as the Python forms on every CPU.

Only ``+ - * /``, comparisons, ``floor``, ``frexp`` and ``ldexp`` are used: IEEE 754 rounds them
exactly, everywhere.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from edlc import portable_math
from edlc._jit import njit

__all__ = [
    "Follows",
    "Observations",
    "OfferColumns",
    "Reports",
    "Trust",
    "advert_numbers",
    "choose_offers",
    "deliver",
    "exp",
    "log",
    "note_reports",
    "observe_earnings",
    "pick_teacher",
    "take_as_sent",
    "tally_offers",
]

EARNINGS_RATE = 0.05
"""Rate of the running means of the damage and ticks per delivery a teacher's students report."""
PRIOR_DELIVERIES = 5.0
"""How many reported deliveries the prior (plan and exploration) is worth."""
MAX_EPSILON = 0.9
"""The exploration rate an advertisement counts at most."""

Array = np.ndarray[Any, Any]


class Trust(NamedTuple):
    """The students' trust in their teachers and what judges it, for ``N`` students, ``T`` teachers.

    :func:`note_reports` notes the teachers followed (``used``, ``promised``); :func:`deliver`
    judges them and updates the rest.
    """

    trust: Array
    """float64 ``(N, T)`` each student's trust in each teacher."""
    baseline: Array
    """float64 ``(N,)`` running mean of each student's log factors (``nan``: none yet)."""
    used: Array
    """bool ``(N, T)`` the teachers each student followed since its last delivery."""
    promised: Array
    """float64 ``(N, T, 2)`` what they promised for one delivery: (reward, damage)."""
    last_delivery: Array
    """int64 ``(N,)`` tick of each student's last delivery."""
    lo: float
    """The trust range's floor."""
    hi: float
    """The trust range's ceiling."""
    rate: float
    """Rate of the baseline's running mean."""


class Observations(NamedTuple):
    """What to tell each followed teacher of a delivery, as columns (room for ``N * T`` rows)."""

    robot: Array
    """int64 the delivering robot."""
    teacher: Array
    """int64 the teacher it followed."""
    damage: Array
    """float64 its movement cost since its last delivery."""
    ticks: Array
    """int64 the ticks since its last delivery."""


class Follows(NamedTuple):
    """Whose plans each student's decision groups follow: int32 ``(N, GROUPS)`` arrays."""

    teacher: Array
    """The teacher whose plan each group follows (-1: none)."""
    plan: Array
    """The plan slot each group follows (-1: none)."""
    source: Array
    """The teacher's slot each group's copy came from (-1: none)."""


class OfferColumns(NamedTuple):
    """The plan offers of a visit as columns (room for every student's)."""

    robot: Array
    """int64 the student offered a plan."""
    teacher: Array
    """int64 the teacher offering it."""
    groups: Array
    """int64 bit mask of the decision groups asked for."""
    accepted: Array
    """bool whether the student takes it."""
    entries: Array
    """int64 the table entries the plan message carries (its groups' rows times nodes)."""


class Reports(NamedTuple):
    """A visit's counts of samples reported, and their scratch."""

    where: Array
    """Scratch: int64 ``(N,)`` all -1 (a robot's position among the visitors; left all -1)."""
    reports: Array
    """int64 ``(len(robots), T)`` how many samples each visitor reports to each teacher."""
    owned: Array
    """int64 ``(T,)`` how many of the samples go to each teacher."""


_INV_LN2 = portable_math._INV_LN2
_LN2_HI = portable_math._LN2_HI
_LN2_LO = portable_math._LN2_LO
_SQRT_HALF = portable_math._SQRT_HALF
_EXP_MAX = portable_math._EXP_MAX
_EXP_MIN = portable_math._EXP_MIN
_EXP_C = np.array(portable_math._EXP_COEFFS)
_LOG_C = np.array(portable_math._LOG_COEFFS)


@njit
def _horner(coeffs, z):
    acc = coeffs[0] * z + coeffs[1]
    for i in range(2, coeffs.size):
        acc = acc * z + coeffs[i]
    return acc


@njit
def exp(x):
    """:func:`edlc.portable_math.exp`, compiled (the same bits)."""
    if x != x:
        return x
    if x > _EXP_MAX:
        return math.inf
    if x < _EXP_MIN:
        return 0.0
    k = math.floor(x * _INV_LN2 + 0.5)
    r = (x - k * _LN2_HI) - k * _LN2_LO
    return math.ldexp(_horner(_EXP_C, r), int(k))


@njit
def log(x):
    """:func:`edlc.portable_math.log`, compiled (the same bits)."""
    if not x > 0.0:
        return -math.inf if x == 0.0 else math.nan
    if x == math.inf:
        return x
    m, e = math.frexp(x)
    if m < _SQRT_HALF:
        m, e = m * 2.0, e - 1
    f = m - 1.0
    s = f / (2.0 + f)
    z = s * s
    return e * _LN2_HI + (2.0 * s * _horner(_LOG_C, z) + e * _LN2_LO)


@njit
def pick_teacher(trust_row, rates, u):
    """Teacher ``t`` with probability ``trust[t] * rate[t] / sum``: the first cdf above u * sum."""
    n = rates.size
    if n == 1:
        return 0
    total = 0.0
    cdf = np.empty(n)
    for t in range(n):
        total += trust_row[t] * rates[t]
        cdf[t] = total
    x = u * total
    count = 0
    for t in range(n):
        if cdf[t] <= x:
            count += 1
    return min(count, n - 1)


@njit
def note_reports(robots, s_robot, owner, follows, promises, trust_state, report_all, counts):
    """Note whose decisions the handed-in samples followed; count each visitor's reports.

    For each sample whose move followed teacher ``t``: the student used ``t`` since its last
    delivery, with the promises of the plan its first group following ``t`` holds. Then the
    sample counts as reported to ``t`` (with ``report_all``: to every teacher) if its robot is
    one of the visitors.

    Args:
        robots: int64 the visiting robots, in order.
        s_robot: int32 each sample's robot.
        owner: int32 the teacher whose decision each sample followed.
        follows: :class:`Follows` (``teacher`` and ``plan`` are read).
        promises: float64 ``(P, 2)`` each slot's promised (reward, damage).
        trust_state: :class:`Trust` (``used`` and ``promised`` are updated).
        report_all: Every sample goes to every teacher.
        counts: :class:`Reports` (``where`` all -1, ``reports`` zeros: the counts are added;
            ``owned`` is written).
    """
    teacher, plan, _ = follows
    _, _, used, promised, _, _, _, _ = trust_state
    where, reports, owned = counts
    n_t = reports.shape[1]
    for u in range(n_t):
        owned[u] = s_robot.size if report_all else 0
    for i in range(robots.size):
        where[robots[i]] = i
    for j in range(s_robot.size):
        r, t = s_robot[j], owner[j]
        if t >= 0 and not report_all:
            owned[t] += 1
        if t >= 0:
            for g in range(teacher.shape[1]):
                if teacher[r, g] == t:
                    used[r, t] = True
                    promised[r, t, 0] = promises[plan[r, g], 0]
                    promised[r, t, 1] = promises[plan[r, g], 1]
                    break
        i = where[r]
        if i < 0:
            continue
        if report_all:
            for u in range(n_t):
                reports[i, u] += 1
        elif t >= 0:
            reports[i, t] += 1
    for i in range(robots.size):
        where[robots[i]] = -1


@njit
def choose_offers(robots, u, trust, rates, follows, current, crossover, offers):
    """The plan offers of the visiting students, in robot order (then by the first group asked).

    Args:
        robots: int64 the visiting robots, in order.
        u: float64 ``(1 + GROUPS, N)`` the school's draws of this tick (row 0: acceptance, row
            ``1 + g``: the choice for group ``g``; without crossover row 1 chooses for all).
        trust: float64 ``(N, T)`` the students' trust.
        rates: float64 ``(T,)`` each teacher's advertised rate per tick, floored at the minimum.
        follows: :class:`Follows` (``teacher`` and ``source`` are read).
        current: int32 ``(T,)`` each teacher's current plan slot.
        crossover: Choose a teacher per decision group.
        offers: :class:`OfferColumns`: the offers' ``robot``, ``teacher``, ``groups`` and
            ``accepted`` are written (room for ``robots.size * GROUPS`` of them).

    Returns:
        The number of offers written.
    """
    teacher, _, source = follows
    out_robot, out_teacher, out_groups, out_accepted, _ = offers
    groups = source.shape[1]
    single = rates.size == 1
    picks = np.empty(groups, np.int64)
    n = 0
    for i in range(robots.size):
        r = robots[i]
        for g in range(groups):
            picks[g] = pick_teacher(trust[r], rates, u[1 + g if crossover else 1, r])
        first = n
        for g in range(groups):
            t = picks[g]
            if source[r, g] == current[t] and teacher[r, g] == t:
                continue
            slot = -1
            for j in range(first, n):
                if out_teacher[j] == t:
                    slot = j
            if slot < 0:
                slot = n
                n += 1
                out_robot[slot] = r
                out_teacher[slot] = t
                out_groups[slot] = 0
                out_accepted[slot] = single or u[0, r] < min(1.0, trust[r, t])
            out_groups[slot] |= 1 << g
    return n


@njit
def deliver(robots, delivered, damage, tick, trust_state, observations):
    """Judge the teachers each delivering student followed; reset its tallies.

    Args:
        robots: int64 the delivering robots, in order.
        delivered: float64 ``(N,)`` reward since the last delivery (reset to 0 here).
        damage: float64 ``(N,)`` movement cost since the last delivery (reset to 0 here).
        tick: The tick now.
        trust_state: :class:`Trust`: ``trust`` is updated (then divided by each row's maximum),
            ``baseline`` and ``last_delivery`` updated, ``used`` cleared.
        observations: :class:`Observations`: what to tell each followed teacher (room for
            ``robots.size * T`` rows).

    Returns:
        The number of observations written.
    """
    trust, baseline, used, promised, last_delivery, lo, hi, rate = trust_state
    obs_robot, obs_teacher, obs_damage, obs_ticks = observations
    n_t = trust.shape[1]
    n = 0
    for i in range(robots.size):
        r = robots[i]
        reward, dmg = delivered[r], damage[r]
        ticks = tick - last_delivery[r]
        last_delivery[r] = tick
        base = baseline[r]
        for t in range(n_t):
            if not used[r, t]:
                continue
            obs_robot[n] = r
            obs_teacher[n] = t
            obs_damage[n] = dmg
            obs_ticks[n] = ticks
            n += 1
            expected_reward, expected_damage = promised[r, t, 0], promised[r, t, 1]
            promise = expected_reward + expected_damage
            factor = (reward + 1) / (promise + 1) * (expected_damage + 1) / (dmg + 1)
            if not (math.isfinite(factor) and factor > 0):
                continue
            log_factor = log(factor)
            if math.isnan(base):
                base = log_factor
            relative = log_factor - base
            base += rate * (log_factor - base)
            value = trust[r, t] * exp(relative)
            value = value if value > lo else lo  # max(lo, value)
            trust[r, t] = value if value < hi else hi  # min(hi, value)
        baseline[r] = base
        top = trust[r, 0]
        for t in range(1, n_t):
            if trust[r, t] > top:
                top = trust[r, t]
        if top > 0:
            for t in range(n_t):
                value = trust[r, t] / top
                trust[r, t] = lo if lo > value else value  # max(value, lo)
        for t in range(n_t):
            used[r, t] = False
        delivered[r] = 0.0
        damage[r] = 0.0
    return n


@njit(inline="always")
def observe_earnings(count, mean_damage, mean_ticks, damage, ticks):
    """One delivery reported to a teacher: its running means ``(count, damage, ticks)`` after it.

    The first report sets the means; later ones move them by :data:`EARNINGS_RATE`. A report
    with a non-finite damage or tick count is ignored.
    """
    if not (math.isfinite(damage) and math.isfinite(ticks)):
        return count, mean_damage, mean_ticks
    if count == 0:
        return 1, float(damage), float(ticks)
    mean_damage += EARNINGS_RATE * (float(damage) - mean_damage)
    mean_ticks += EARNINGS_RATE * (float(ticks) - mean_ticks)
    return count + 1, mean_damage, mean_ticks


@njit(inline="always")
def advert_numbers(plan_reward, plan_damage, hops, epsilon, promise, count, mean_damage,
                   mean_ticks):  # fmt: skip
    """A teacher's advertisement ``(expected_reward, expected_damage, expected_ticks)``.

    From its plan's promises (``plan_reward``, ``plan_damage``, ``hops`` of its round trips), the
    exploration rate it asks for, what its students reported (``count`` deliveries and the running
    means) and its ``promise`` factor (1: honest; a braggart's inflates the reward and deflates
    the damage). ``docs/teachers.md`` (advertisements) states the rule.
    """
    if not math.isfinite(plan_damage):  # no site reachable in the model
        return plan_reward * promise, plan_damage / promise, math.inf
    gross = plan_reward + plan_damage
    e = 0.0 if epsilon < 0.0 else epsilon  # max(epsilon, 0.0), as Python's max picks
    slow = 1.0 - (MAX_EPSILON if e > MAX_EPSILON else e)  # min(e, MAX_EPSILON)
    damage, ticks = plan_damage / slow, hops / slow
    if count:
        w = count / (count + PRIOR_DELIVERIES)
        damage = (1 - w) * damage + w * mean_damage
        ticks = (1 - w) * ticks + w * mean_ticks if math.isfinite(ticks) else mean_ticks
    return (gross - damage) * promise, damage / promise, ticks


@njit(inline="always")
def advert_rate(expected_reward, expected_ticks):
    """The reward per tick an advertisement promises (0 unless its reward is finite and > 0)."""
    if not (math.isfinite(expected_reward) and expected_reward > 0):
        return 0.0
    return expected_reward / (1.0 if expected_ticks < 1.0 else expected_ticks)  # max(ticks, 1)


@njit
def take_as_sent(n, offers, current, n_targets, n_nodes, follows):
    """The accepted offers over a perfect channel: each student takes the teacher's current slot.

    Args:
        n: The number of offers.
        offers: :class:`OfferColumns` (``entries`` is written: the table entries each offer
            carried, its groups' rows times nodes).
        current: int32 ``(T,)`` each teacher's current plan slot.
        n_targets: The plans' targets (the rows of a table: all slots share its shape).
        n_nodes: The plans' nodes (a table's columns).
        follows: :class:`Follows` (updated where accepted).
    """
    robot, teacher, groups, accepted, entries = offers
    plan_teacher, plan, source = follows
    for j in range(n):
        r, t, mask = robot[j], teacher[j], groups[j]
        slot = current[t]
        rows = 0
        for g in range(plan.shape[1]):
            if not mask >> g & 1:
                continue
            rows += 1 if g == 0 else n_targets - 1
            if accepted[j]:
                plan[r, g] = slot
                plan_teacher[r, g] = t
                source[r, g] = slot
        entries[j] = rows * n_nodes


@njit
def tally_offers(n, teacher, accepted, offered, taken):
    """Count ``n`` offers and their acceptances per teacher (``offered``, ``taken``: updated)."""
    for j in range(n):
        offered[teacher[j]] += 1
        if accepted[j]:
            taken[teacher[j]] += 1
