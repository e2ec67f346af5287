"""Choosing a teacher: probability proportional to ``trust * rate`` (advertised reward per tick).

Checked three ways: the inverse-CDF pick is exact for any weights (hypothesis), a uniform grid of
draws gives the proportions to within the grid step, and whole home visits of many students
(the school's own random draws) fall within binomial bands - per decision group with crossover,
the groups drawn independently.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from school_helpers import DECISIONS, arrive_home, make_swarm, tiny_graph

from edlc.sim.graph import NavGraph
from edlc.teachers.braggart import BraggartTeacher
from edlc.teachers.dp import DPTeacher
from edlc.teachers.messages import MessageKind
from edlc.teachers.oracle import OracleTeacher


def promising(factors) -> list:
    """Teachers on the tiny world whose expected rewards are ``factor * 9965`` (oracle: 1)."""
    g = tiny_graph()
    return [
        OracleTeacher(g, decision_ids=DECISIONS)
        if f == 1.0
        else BraggartTeacher(g, promise=f, name=f"b{i}", decision_ids=DECISIONS)
        for i, f in enumerate(factors)
    ]


def expected_rewards(sch) -> np.ndarray:
    return np.array([sch.book.plans[s].expected_reward for s in sch.current])


def rates(sch) -> np.ndarray:
    """The weights' second factor: each teacher's advertised reward per tick (floored)."""
    return np.maximum([t.advertise().rate for t in sch.teachers], 1e-6)


def lost_teacher() -> DPTeacher:
    """A DP teacher whose map reaches no victim site: expected reward -inf (weight: trust)."""
    g = tiny_graph()
    keep = ~np.isin(g.indices, [1, 2])  # no edge into a site
    model = NavGraph.from_edges(
        g.src[keep], g.indices[keep], g.cost[keep], g.coords, home=0, sites=(1, 2)
    )
    return DPTeacher(model, name="lost", decision_ids=DECISIONS)


def test_expected_rewards_are_the_known_ones():
    _, sch = make_swarm(promising([1.0, 2.0, 0.5]), 1)
    np.testing.assert_allclose(expected_rewards(sch), [9965.0, 19930.0, 4982.5])
    _, sch = make_swarm([*promising([1.0]), lost_teacher()], 1)
    assert expected_rewards(sch)[1] == -np.inf


def test_advert_counts_exploration_then_moves_to_what_students_earned():
    from edlc.teachers.advert import PRIOR_DELIVERIES, round_trip_hops

    g = tiny_graph()
    calm, wild = (DPTeacher(g, name=n, decision_ids=DECISIONS) for n in ("calm", "wild"))
    calm._epsilon, wild._epsilon = 0.0, 0.5
    plan = calm.plan()
    a, b = calm.advertise(), wild.advertise()
    hops = round_trip_hops(plan)
    assert (a.expected_damage, a.expected_ticks) == (plan.expected_damage, hops)
    assert (b.expected_damage, b.expected_ticks) == (2 * plan.expected_damage, 2 * hops)
    assert b.rate < a.rate  # the same model, more exploration: less per tick
    for _ in range(40):  # its students report costlier, slower trips than the model says
        calm.observe_delivery(3 * plan.expected_damage, 5 * hops)
    c = calm.advertise()
    w = 40 / (40 + PRIOR_DELIVERIES)
    assert c.expected_damage == pytest.approx((1 - w + 3 * w) * plan.expected_damage)
    assert c.expected_ticks == pytest.approx((1 - w + 5 * w) * hops)
    assert c.expected_reward == pytest.approx(10010.0 - c.expected_damage)


def test_students_choose_the_teacher_whose_students_earn_more():
    g = tiny_graph()
    fast, slow = (DPTeacher(g, name=n, decision_ids=DECISIONS) for n in ("fast", "slow"))
    for _ in range(30):
        fast.observe_delivery(40.0, 10)
        slow.observe_delivery(40.0, 40)
    _, sch = make_swarm([fast, slow], 1)
    w = rates(sch)
    assert w[0] / w[1] == pytest.approx(fast.advertise().rate / slow.advertise().rate)
    assert w[0] > 2.5 * w[1]


@settings(max_examples=200, deadline=None)
@given(
    trust=st.lists(st.floats(1e-3, 1e3), min_size=2, max_size=4),
    u=st.floats(0.0, 1.0, exclude_max=True),
)
def test_pick_is_the_inverse_cdf_of_the_weights(trust, u):
    factors = [1.0, 2.0, 0.5, 3.0][: len(trust)]
    _, sch = make_swarm(promising(factors), 1)
    sch.trust[0] = trust
    w = np.array(trust) * rates(sch)
    cdf = np.cumsum(w)
    t = sch.pick(0, u)
    assert 0 <= t < len(trust)
    lo = cdf[t - 1] if t else 0.0
    assert lo <= u * cdf[-1] <= cdf[t] * (1 + 1e-12)


def test_a_grid_of_draws_gives_the_weights_exactly():
    _, sch = make_swarm([*promising([1.0, 3.0, 0.5]), lost_teacher()], 1)
    sch.trust[0] = [0.7, 0.1, 1.0, 900.0]
    w = sch.trust[0] * rates(sch)  # the lost one weighs 900 * 1e-6
    m = 20_000
    picks = np.array([sch.pick(0, (i + 0.5) / m) for i in range(m)])
    freq = np.bincount(picks, minlength=4) / m
    np.testing.assert_allclose(freq, w / w.sum(), atol=2 / m)


def requested(sch, n_teachers: int) -> np.ndarray:
    """Per student, the teacher of its first plan request this tick, per decision group."""
    log = sch.messages
    out = np.full((len(sch.trust), 2), -1)
    for kind, r, t, node in zip(log.kind, log.robot, log.teacher, log.node, strict=True):
        if kind == MessageKind.PLAN_REQUEST:
            for g, group_node in enumerate((DECISIONS[0], DECISIONS[-1])):
                if group_node in node.split(","):
                    out[r, g] = t
    return out


def band(p: float, n: int, z: float = 4.5) -> float:
    return z * np.sqrt(p * (1 - p) / n)


def test_home_visits_choose_within_binomial_bands():
    n = 6000
    swarm, sch = make_swarm(promising([1.0, 2.0, 0.5]), n, seed=5)
    trust = np.array([0.3, 0.05, 1.0])
    sch.trust[:] = trust
    arrive_home(swarm, sch, np.arange(n), tick=0, deliver=False)
    got = requested(sch, 3)
    assert (got[:, 0] == got[:, 1]).all()  # without crossover one teacher for both groups
    w = trust * rates(sch)
    p = w / w.sum()
    freq = np.bincount(got[:, 0], minlength=3) / n
    for t in range(3):
        assert abs(freq[t] - p[t]) < band(p[t], n), (t, freq, p)
    # acceptance: with probability min(1, trust)
    plans = [i for i, k in enumerate(sch.messages.kind) if k == MessageKind.PLAN]
    for t in range(3):
        acc = [sch.messages.accepted[i] for i in plans if sch.messages.teacher[i] == t]
        q = min(1.0, trust[t])
        assert abs(np.mean(acc) - q) <= band(q, len(acc)) + 1e-12, (t, np.mean(acc), q)


def test_crossover_chooses_per_group_independently():
    n = 6000
    swarm, sch = make_swarm(promising([1.0, 2.0]), n, seed=8, crossover=True)
    sch.trust[:] = [1.0, 0.5]  # equal weights: 9965 vs 0.5 * 19930
    arrive_home(swarm, sch, np.arange(n), tick=0, deliver=False)
    got = requested(sch, 2)
    assert (got >= 0).all()
    for g in range(2):
        freq = np.mean(got[:, g] == 0)
        assert abs(freq - 0.5) < band(0.5, n)
    mixed = np.mean(got[:, 0] != got[:, 1])  # independent groups: 2 * p * (1 - p)
    assert abs(mixed - 0.5) < band(0.5, n)
    # one request per teacher and student, naming the groups it is for
    log = sch.messages
    reqs = [
        (r, t)
        for k, r, t in zip(log.kind, log.robot, log.teacher, strict=True)
        if k == MessageKind.PLAN_REQUEST
    ]
    assert len(reqs) == len(set(reqs))


def test_single_teacher_is_always_chosen_and_accepted():
    swarm, sch = make_swarm(promising([1.0]), 50, seed=1, base_trust=1e-3)
    arrive_home(swarm, sch, np.arange(50), tick=0, deliver=False)
    assert all(
        sch.messages.accepted[i] for i, k in enumerate(sch.messages.kind) if k == MessageKind.PLAN
    )
    assert (swarm.arrays.teacher == 0).all()
    assert (swarm.arrays.plan == sch.current[0]).all()


def test_a_student_holding_the_current_plan_asks_for_nothing():
    swarm, sch = make_swarm(promising([1.0]), 3, seed=1)
    arrive_home(swarm, sch, np.arange(3), tick=0, deliver=False)
    assert sch.offered[0] == 3
    arrive_home(swarm, sch, np.arange(3), tick=1, deliver=False)
    assert len(sch.messages) == 0 and sch.offered[0] == 3
