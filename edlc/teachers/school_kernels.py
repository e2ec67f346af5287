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

import numpy as np

from edlc import portable_math
from edlc._jit import njit

__all__ = [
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
def note_reports(  # noqa: D417 - arguments described in groups
    robots,
    s_robot,
    owner,
    teacher,
    plan,
    promises,
    used,
    promised,
    report_all,
    where,
    reports,
    owned,
):
    """Note whose decisions the handed-in samples followed; count each visitor's reports.

    For each sample whose move followed teacher ``t``: the student used ``t`` since its last
    delivery, with the promises of the plan its first group following ``t`` holds. Then the
    sample counts as reported to ``t`` (with ``report_all``: to every teacher) if its robot is
    one of the visitors.

    Args:
        robots: int64 the visiting robots, in order.
        s_robot, owner: int32 each sample's robot and the teacher whose decision it followed.
        teacher, plan: int32 ``(N, GROUPS)`` whose plan each group follows, and its slot.
        promises: float64 ``(P, 2)`` each slot's promised (reward, damage).
        used, promised: The students' teachers followed and their promises (updated).
        report_all: Every sample goes to every teacher.
        where: int64 ``(N,)`` all -1 (scratch; left all -1).
        reports: int64 ``(len(robots), T)`` zeros; the counts are added here.
        owned: int64 ``(T,)`` output: how many of the samples go to each teacher.
    """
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
def choose_offers(  # noqa: D417 - arguments described in groups
    robots,
    u,
    trust,
    rates,
    source,
    current,
    teacher,
    crossover,
    out_robot,
    out_teacher,
    out_groups,
    out_accepted,
):
    """The plan offers of the visiting students, in robot order (then by the first group asked).

    Args:
        robots: int64 the visiting robots, in order.
        u: float64 ``(1 + GROUPS, N)`` the school's draws of this tick (row 0: acceptance, row
            ``1 + g``: the choice for group ``g``; without crossover row 1 chooses for all).
        trust: float64 ``(N, T)`` the students' trust.
        rates: float64 ``(T,)`` each teacher's advertised rate per tick, floored at the minimum.
        source: int32 ``(N, GROUPS)`` the plan slot each group's copy came from.
        current: int32 ``(T,)`` each teacher's current plan slot.
        teacher: int32 ``(N, GROUPS)`` whose plan each group follows.
        crossover: Choose a teacher per decision group.
        out_robot, out_teacher, out_groups, out_accepted: The offers (robot, teacher, bit mask of
            the groups asked for, accepted); room for ``robots.size * GROUPS`` of them.

    Returns:
        The number of offers written.
    """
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
def deliver(  # noqa: D417 - arguments described in groups
    robots,
    delivered,
    damage,
    tick,
    last_delivery,
    trust,
    baseline,
    used,
    promised,
    lo,
    hi,
    rate,
    obs_robot,
    obs_teacher,
    obs_damage,
    obs_ticks,
):
    """Judge the teachers each delivering student followed; reset its tallies.

    Args:
        robots: int64 the delivering robots, in order.
        delivered, damage: float64 ``(N,)`` reward and movement cost since the last delivery
            (reset to 0 here).
        tick: The tick now.
        last_delivery: int64 ``(N,)`` tick of each student's last delivery (updated).
        trust: float64 ``(N, T)`` (updated, then divided by each row's maximum).
        baseline: float64 ``(N,)`` running mean of each student's log factors (``nan``: none yet).
        used: bool ``(N, T)`` teachers followed since the last delivery (cleared).
        promised: float64 ``(N, T, 2)`` their promised (reward, damage) per delivery.
        lo, hi: The trust range.
        rate: Rate of the baseline's running mean.
        obs_robot, obs_teacher, obs_damage, obs_ticks: What to tell each followed teacher (room
            for ``robots.size * T`` rows).

    Returns:
        The number of observations written.
    """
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
def take_as_sent(  # noqa: D417 - arguments described in groups
    n, robot, teacher, groups, accepted, current, n_targets, n_nodes, plan, follows, source,
    entries,
):  # fmt: skip
    """The accepted offers over a perfect channel: each student takes the teacher's current slot.

    Args:
        n: The number of offers; ``robot``, ``teacher``, ``groups`` (bit mask of the groups asked
            for) and ``accepted`` are their columns.
        current: int32 ``(T,)`` each teacher's current plan slot.
        n_targets, n_nodes: The plans' table shape (all slots share it).
        plan, follows, source: int32 ``(N, GROUPS)`` the students' slots, the teachers they
            follow and where each copy came from (updated where accepted).
        entries: Output: the table entries each offer carried (its groups' rows times nodes).
    """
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
                follows[r, g] = t
                source[r, g] = slot
        entries[j] = rows * n_nodes


@njit
def tally_offers(n, teacher, accepted, offered, taken):
    """Count ``n`` offers and their acceptances per teacher (``offered``, ``taken``: updated)."""
    for j in range(n):
        offered[teacher[j]] += 1
        if accepted[j]:
            taken[teacher[j]] += 1
