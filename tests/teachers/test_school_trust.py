"""Trust: students compare what a teacher promised with what its plan gave them (school.py).

``factor = (reward + 1) / (promised + 1) * (expected_damage + 1) / (damage + 1)`` for each teacher
followed since the last delivery, judged against the student's own baseline:
``trust <- trust * factor / baseline`` where ``log(baseline)`` is the running mean (rate
``BASELINE_RATE``, started at the student's first log factor) of its log factors; then the
student's trust values are divided by their largest. Driven by hand (the school hooks in the rescue
XBT's order: home visit, then drop-off) and checked on a recorded mix run of an honest oracle and
an over-promising braggart.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from school_helpers import DECISIONS, arrive_home, make_swarm, tiny_graph, trip

from edlc.experiment import RunConfig, run
from edlc.record import read_run
from edlc.sim.scenario import load_scenario
from edlc.teachers.braggart import BraggartTeacher
from edlc.teachers.oracle import OracleTeacher
from edlc.teachers.school import BASELINE_RATE, TRUST_RANGE

ORACLE, BRAGGART = 0, 1


def teachers(promise: float = 3.0):
    g = tiny_graph()
    return [
        OracleTeacher(g, decision_ids=DECISIONS),
        BraggartTeacher(g, promise=promise, decision_ids=DECISIONS),
    ]


def follow(swarm, sch, robot: int, t: int) -> None:
    """Make ``robot`` hold teacher ``t``'s current plan for both decision groups."""
    swarm.arrays.teacher[robot] = t
    swarm.arrays.plan[robot] = sch.current[t]
    sch.source[robot] = sch.current[t]


def factor(plan, reward: float, damage: float) -> float:
    promised = plan.expected_reward + plan.expected_damage
    return (reward + 1) / (promised + 1) * (plan.expected_damage + 1) / (damage + 1)


def deliver(swarm, sch, robot: int, t: int, damage: float, tick: int) -> None:
    """``robot`` makes a round trip with teacher ``t``'s plan and delivers a victim at home."""
    follow(swarm, sch, robot, t)
    trip(swarm, robot, damage, tick=tick)
    arrive_home(swarm, sch, [robot], tick=tick)


def test_honest_delivery_keeps_trust_and_braggart_loses_it_at_once():
    swarm, sch = make_swarm(teachers(), 3)
    plans = [sch.book.plans[s] for s in sch.current]
    d = plans[ORACLE].expected_damage  # both teach the true routes: a trip costs what it says
    f_braggart = factor(plans[BRAGGART], 10010.0, d)
    assert factor(plans[ORACLE], 10010.0, d) == 1.0 and f_braggart < 0.15
    # a student's first delivery is its own baseline: whoever it followed, trust does not move
    for r, t in ((0, ORACLE), (1, ORACLE), (2, BRAGGART)):
        deliver(swarm, sch, r, t, d, tick=1)
    assert sch.trust.tolist() == [[1.0, 1.0]] * 3
    # against an honest baseline the braggart loses at once; the honest teacher keeps its word
    deliver(swarm, sch, 0, ORACLE, d, tick=2)
    deliver(swarm, sch, 1, BRAGGART, d, tick=2)
    deliver(swarm, sch, 2, ORACLE, d, tick=2)  # (the braggart first: the oracle beats the baseline)
    assert sch.trust[0].tolist() == [1.0, 1.0]
    for r in (1, 2):
        assert sch.trust[r, ORACLE] == 1.0
        assert sch.trust[r, BRAGGART] == pytest.approx(f_braggart, rel=1e-12)


def expected_trust(
    base: float, deliveries: list[tuple[int, float]], clamped: list[bool] | None = None
) -> np.ndarray:
    """The trust row of a student after ``deliveries`` (teacher's factor each), by the rule.

    ``clamped`` (if given) gets one entry per delivery: whether the trust hit a bound.
    """
    lo, hi = TRUST_RANGE
    trust, baseline = np.full(2, base), None
    for who, f in deliveries:
        if baseline is None:
            baseline = np.log(f)  # the first delivery starts the running mean
        raw = trust[who] * f / np.exp(baseline)
        # a value within rounding of a clamp bound: the rule and this model may clamp differently
        assume(not any(abs(raw / bound - 1) < 1e-9 for bound in (lo, hi)))
        trust[who] = min(hi, max(lo, raw))
        if clamped is not None:
            clamped.append(not lo < raw < hi)
        baseline += BASELINE_RATE * (np.log(f) - baseline)
        trust = np.maximum(trust / trust.max(), lo)
    return trust


@settings(max_examples=60, deadline=None)
@given(
    trips=st.lists(
        st.tuples(st.sampled_from([ORACLE, BRAGGART]), st.floats(0.0, 500.0)),
        min_size=1,
        max_size=4,
    ),
    base=st.floats(0.5, 5.0),
    promise=st.floats(0.5, 4.0),
)
def test_one_delivery_changes_the_trust_ratio_by_the_formula(trips, base, promise):
    swarm, sch = make_swarm(teachers(promise), 1, base_trust=base)
    plans = [sch.book.plans[s] for s in sch.current]
    factors = [(who, factor(plans[who], 10010.0, damage)) for who, damage in trips]
    for k, (who, damage) in enumerate(trips, start=1):
        ratio = sch.trust[0, who] / sch.trust[0, 1 - who]
        deliver(swarm, sch, 0, who, damage, tick=k)
        clamps: list[bool] = []
        expected = expected_trust(base, factors[:k], clamps)
        np.testing.assert_allclose(sch.trust[0], expected, rtol=1e-9)
        assert sch.trust[0].max() == 1.0  # relative: the most trusted teacher has trust 1
        assert swarm.arrays.delivered[0] == 0.0 and swarm.arrays.damage[0] == 0.0
        if k == 1:  # the first delivery is the baseline: the ratio does not move
            assert sch.trust[0].tolist() == [1.0, 1.0]
        elif sch.trust[0].min() > 10 * TRUST_RANGE[0] and not any(clamps[:k]):  # no clamping
            # one delivery changes the ratio by factor / baseline, the baseline being the
            # running mean of the log factors before it
            logs = [np.log(f) for _, f in factors[: k - 1]]
            b = logs[0]
            for lf in logs[1:]:
                b += BASELINE_RATE * (lf - b)
            new_ratio = sch.trust[0, who] / sch.trust[0, 1 - who]
            assert new_ratio == pytest.approx(ratio * factors[k - 1][1] / np.exp(b), rel=1e-9)


def test_trust_judges_the_plan_the_trip_was_made_with_not_the_one_just_taken():
    """home_visit runs before drop_off: the new plan taken at home must not get the blame."""
    swarm, sch = make_swarm(teachers(), 1, seed=3)
    oracle_plan = sch.book.plans[sch.current[ORACLE]]
    deliver(swarm, sch, 0, ORACLE, oracle_plan.expected_damage, tick=1)  # baseline: log 1 = 0
    assert sch.baseline[0] == 0.0
    follow(swarm, sch, 0, ORACLE)
    sch.trust[0] = [0.01, 1.0]  # the next pick is the braggart (probability > 0.99)
    d = 2 * oracle_plan.expected_damage + 1  # a costly trip: the oracle loses trust
    trip(swarm, 0, d, tick=2)
    arrive_home(swarm, sch, [0], tick=2)
    assert swarm.arrays.teacher[0].tolist() == [BRAGGART, BRAGGART]  # switched at this visit
    assert sch.trust[0, BRAGGART] == 1.0
    f = factor(oracle_plan, 10010.0, d)
    assert f < 0.6
    assert sch.trust[0, ORACLE] == pytest.approx(0.01 * f)  # factor / baseline, baseline 1


def test_every_teacher_followed_since_the_last_delivery_is_judged():
    swarm, sch = make_swarm(teachers(), 1, seed=3)
    follow(swarm, sch, 0, ORACLE)
    sch.trust[0] = [0.5, 1.0]
    plans = [sch.book.plans[s] for s in sch.current]
    trip(swarm, 0, 20.0, n_moves=2)
    swarm.arrays.delivered[0] = 0.0  # half a trip: passes home without a victim
    arrive_home(swarm, sch, [0], tick=1, deliver=False)
    assert sch.trust[0].tolist() == [0.5, 1.0]
    t_next = int(swarm.arrays.teacher[0, 0])
    if t_next == ORACLE:  # stayed with the oracle: make the second half follow the braggart
        follow(swarm, sch, 0, BRAGGART)
    trip(swarm, 0, 25.0, n_moves=2)
    arrive_home(swarm, sch, [0], tick=2)
    f_o, f_b = (factor(p, 10010.0, 45.0) for p in plans)
    raw = np.array([0.5 * f_o, 1.0 * f_b])
    np.testing.assert_allclose(sch.trust[0], np.maximum(raw / raw.max(), TRUST_RANGE[0]))


def test_braggart_trust_and_share_fall_toward_zero_when_the_honest_teacher_keeps_its_word():
    n, rounds = 40, 30
    swarm, sch = make_swarm(teachers(), n, seed=11)
    plans = [sch.book.plans[s] for s in sch.current]
    d = plans[ORACLE].expected_damage
    f_braggart = factor(plans[BRAGGART], 10010.0, d)
    robots = np.arange(n)
    arrive_home(swarm, sch, robots, tick=0, deliver=False)  # everyone takes a first plan
    start_share = float(np.mean(swarm.arrays.teacher[:, 0] == BRAGGART))
    followed = np.zeros((n, 2), bool)  # which teachers each student has delivered with
    shares, trust = [], []
    for k in range(1, rounds + 1):
        for r in robots.tolist():
            followed[r, swarm.arrays.teacher[r, 0]] = True
            trip(swarm, r, d, tick=k)
        arrive_home(swarm, sch, robots, tick=k)
        shares.append(float(np.mean(swarm.arrays.teacher[:, 0] == BRAGGART)))
        trust.append(float(sch.mean_trust()[BRAGGART]))
        assert np.all(sch.trust[:, ORACLE] == 1.0)  # the honest teacher keeps its trust
        # a student that has delivered with both judges the braggart against its honest
        # deliveries and trusts it at most one factor; the others have nothing to compare with
        both = followed.all(axis=1)
        assert (sch.trust[both, BRAGGART] <= f_braggart * (1 + 1e-12)).all()
        assert (sch.trust[~both] == 1.0).all()
    assert start_share > 0.5  # it promises 3x: at equal trust students pick it first
    assert np.all(np.diff(trust) <= 1e-15)  # never recovers
    assert trust[9] < 0.5 * trust[0]
    # toward zero: most students at the floor, hardly any plan taken from it
    assert trust[-1] < 5 * TRUST_RANGE[0]
    assert np.median(sch.trust[:, BRAGGART]) == TRUST_RANGE[0]
    assert max(shares[-10:]) <= 1 / n and shares[-1] == 0.0


@pytest.fixture(scope="module")
def mix_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("trust") / "mix.mcap"
    sc = load_scenario("small", {"seed": 7})
    run(RunConfig(scenario=sc, teachers=("oracle", "braggart"), mix=True), path)
    return read_run(path, topics=["/episodes", "/swarm/state", "/messages"])


def test_recorded_trust_of_the_braggart_stays_below_the_oracle(mix_run):
    ep = mix_run.frame("/episodes").pivot(index="episode", columns="teacher", values="trust")
    assert (ep["oracle"] > ep["braggart"]).all()
    assert ep["oracle"].min() > 0.75  # the honest teacher keeps its trust (~1)
    assert ep["braggart"].max() < 0.5
    # the first deliveries only set the students' baselines; after them the braggart is lower
    assert ep["braggart"].iloc[1:].max() < ep["braggart"].iloc[0]


def test_recorded_share_of_robots_following_the_braggart_falls(mix_run):
    st_ = mix_run.frame("/swarm/state")
    braggart = st_["teacher"] == 1
    first_ticks = braggart[st_["tick"] < 3].mean()
    later = braggart[st_["episode"] >= 2].groupby(st_["episode"]).mean()
    assert first_ticks > 0.5
    assert later.max() < 0.2
    deliveries = mix_run.frame("/episodes").pivot(
        index="episode", columns="teacher", values="deliveries"
    )
    assert deliveries["braggart"].sum() < 0.25 * deliveries["oracle"].sum()
