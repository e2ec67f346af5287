"""The school's compiled loops against the rules written out in plain Python (the specification)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from edlc import portable_math
from edlc.codes import MessageKind
from edlc.teachers import school_kernels as sk
from edlc.teachers.school import BASELINE_RATE, TRUST_RANGE

finite = st.floats(-800.0, 800.0, allow_nan=False)
positive = st.floats(1e-300, 1e300, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(finite)
def test_compiled_exp_has_the_bits_of_portable_exp(x: float) -> None:
    assert math.copysign(1, sk.exp(x)) == 1
    assert sk.exp(x) == portable_math.exp(x)


@settings(max_examples=300, deadline=None)
@given(st.one_of(positive, st.sampled_from([0.0, -1.0, math.inf, 5e-324, 1.0])))
def test_compiled_log_has_the_bits_of_portable_log(x: float) -> None:
    got, want = sk.log(x), portable_math.log(x)
    assert got == want or (math.isnan(got) and math.isnan(want))


def _deliver_spec(robots, delivered, damage, tick, last, trust, baseline, used, promised):
    """The trust rule of the school's docstring, one float at a time (the old Python loop)."""
    lo, hi = TRUST_RANGE
    observed = []
    for r in robots:
        reward, dmg = float(delivered[r]), float(damage[r])
        ticks = tick - int(last[r])
        last[r] = tick
        row = trust[r].tolist()
        base = float(baseline[r])
        for t, was_used in enumerate(used[r].tolist()):
            if not was_used:
                continue
            observed.append((r, t, dmg, ticks))
            er, ed = promised[r, t].tolist()
            factor = (reward + 1) / (er + ed + 1) * (ed + 1) / (dmg + 1)
            if not (math.isfinite(factor) and factor > 0):
                continue
            lf = portable_math.log(factor)
            if math.isnan(base):
                base = lf
            relative = lf - base
            base += BASELINE_RATE * (lf - base)
            row[t] = min(hi, max(lo, row[t] * portable_math.exp(relative)))
        baseline[r] = base
        used[r] = False
        top = max(row)
        if top > 0:
            row = [max(v / top, lo) for v in row]
        trust[r] = row
        delivered[r] = damage[r] = 0.0
    return observed


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 6))
def test_deliver_applies_the_trust_rule_exactly(seed: int, n_t: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    state = {
        "delivered": rng.choice([0.0, 10.0, 10010.0, -5.0], n) + rng.random(n),
        "damage": rng.random(n) * rng.choice([1.0, 100.0, 1e6], n),
        "last": rng.integers(0, 50, n),
        "trust": rng.uniform(1e-3, 1.0, (n, n_t)),
        "baseline": np.where(rng.random(n) < 0.3, np.nan, rng.normal(0, 2, n)),
        "used": rng.random((n, n_t)) < 0.6,
        "promised": np.stack(
            [rng.uniform(-100, 10000, (n, n_t)), rng.uniform(0, 500, (n, n_t))], axis=-1
        ),
    }
    robots = np.sort(rng.choice(n, rng.integers(1, n + 1), replace=False)).astype(np.int64)
    spec = {k: v.copy() for k, v in state.items()}
    columns = ("delivered", "damage", "last", "trust", "baseline", "used", "promised")
    d, dmg, last, trust, baseline, used, promised = (spec[k] for k in columns)
    want = _deliver_spec(robots.tolist(), d, dmg, 60, last, trust, baseline, used, promised)
    room = n * n_t
    obs = (
        np.zeros(room, np.int64),
        np.zeros(room, np.int64),
        np.zeros(room),
        np.zeros(room, np.int64),
    )
    trust = sk.Trust(
        state["trust"], state["baseline"], state["used"], state["promised"], state["last"],
        *TRUST_RANGE, BASELINE_RATE,
    )  # fmt: skip
    got = sk.deliver(robots, state["delivered"], state["damage"], 60, trust, sk.Observations(*obs))
    assert list(zip(*(o[:got].tolist() for o in obs), strict=True)) == want
    for key, value in state.items():
        np.testing.assert_array_equal(value, spec[key], err_msg=key)


def _offers_spec(robots, u, trust, rates, source, current, teacher, crossover):
    """Choice and offers as the school's docstring states them (the old Python loop)."""
    out = []
    n_t = rates.size

    def pick(r: int, x: float) -> int:
        if n_t == 1:
            return 0
        cdf = np.cumsum(trust[r] * rates)
        return int(min(np.searchsorted(cdf, x * cdf[-1], side="right"), n_t - 1))

    for r in robots:
        picks = [pick(r, u[1 + g if crossover else 1, r]) for g in range(source.shape[1])]
        by_teacher: dict[int, int] = {}
        for g, t in enumerate(picks):
            if source[r, g] != current[t] or teacher[r, g] != t:
                by_teacher[t] = by_teacher.get(t, 0) | 1 << g
        for t, mask in by_teacher.items():
            out.append((r, t, mask, n_t == 1 or bool(u[0, r] < min(1.0, trust[r, t]))))
    return out


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 6), st.booleans())
def test_choose_offers_follows_the_choice_rule(
    seed: int, n_t: int, n: int, crossover: bool
) -> None:
    rng = np.random.default_rng(seed)
    u = rng.random((3, n))
    trust = rng.uniform(1e-3, 1.0, (n, n_t))
    rates = np.maximum(rng.choice([0.0, 1e-7, 1.0, 37.5], n_t), 1e-6)
    current = rng.integers(0, 5, n_t).astype(np.int32)
    source = rng.integers(-1, 5, (n, 2)).astype(np.int32)
    teacher = rng.integers(-1, n_t, (n, 2)).astype(np.int32)
    robots = np.sort(rng.choice(n, rng.integers(1, n + 1), replace=False)).astype(np.int64)
    want = _offers_spec(robots.tolist(), u, trust, rates, source, current, teacher, crossover)
    room = 2 * n
    buf = (np.zeros(room, np.int64), np.zeros(room, np.int64), np.zeros(room, np.int64))
    accepted = np.zeros(room, np.bool_)
    follows = sk.Follows(teacher, np.full_like(teacher, -1), source)
    offers = sk.OfferColumns(*buf, accepted, np.zeros(room, np.int64))
    got = sk.choose_offers(robots, u, trust, rates, follows, current, crossover, offers)
    rows = list(zip(*(b[:got].tolist() for b in (*buf, accepted)), strict=True))
    assert rows == want


def _school_trace(bandwidth: int | None) -> list[tuple]:
    """Per tick of a small crossover run with three teachers: messages, teachers and tables held."""
    from edlc.experiment import RunConfig
    from edlc.experiment.loop import Simulation
    from edlc.sim.scenario import load_scenario

    over = {"robots": 6, "nodes": 25, "episodes": 3, "ticks": 30, "seed": 3,
            "students.crossover": True, "channel.bandwidth": bandwidth}  # fmt: skip
    sc = load_scenario("small", {k: v for k, v in over.items() if v is not None})
    sim = Simulation(RunConfig(scenario=sc, teachers=("oracle", "dp-red", "dp-black"), mix=True))
    school = sim.swarms[0].school
    arrays = sim.swarms[0].robots.arrays
    trace: list[tuple] = []

    def look(tick: int) -> None:
        tables = school.plan_tables()
        held = np.where((arrays.plan >= 0)[..., None, None], tables[arrays.plan], -2).tobytes()
        source = np.where((school.source >= 0)[..., None, None], tables[school.source], -2)
        columns = tuple(tuple(c) for c in vars(school.messages).values())
        trace.append((tick, columns, arrays.teacher.tobytes(), source.tobytes(), held))

    sim.play(None, None, at_tick=look)
    return trace


def test_offers_taken_at_once_match_the_offer_by_offer_path() -> None:
    # A bandwidth above any table size makes the channel "imperfect" (the offer-by-offer path, a
    # new plan slot per accepted offer) while every entry arrives: the same run as a perfect one.
    bulk, one_by_one = _school_trace(None), _school_trace(10**9)
    plans = [k for _, columns, *_ in bulk for k in columns[0] if k == MessageKind.PLAN]
    assert len(plans) > 20  # offers were made (every episode start, every dp-black replan)
    assert bulk == one_by_one  # messages, teachers, the tables held and their sources (not slots)
