"""Eagerness to exploit (the paper's red and black teachers) and the bounded plan error.

The presets differ in how much exploration they answer model error with:
``eps <- clip(k * eps * error^0.6, 0.01, 0.8)`` on the plan error, k = 3 (black) and k = 10 (red);
``dp`` keeps the original rule (update ratio, infinite on any failure, pinned at the floor).
First with teachers built by hand and fed samples, then in a recorded run with a catastrophe.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from school_helpers import DECISIONS, tiny_graph

from edlc.experiment import RunConfig, run
from edlc.record import read_run
from edlc.sim.rescue.samples import Samples
from edlc.sim.scenario import load_scenario
from edlc.teachers.dp import DPTeacher, EpsilonSchedule, fold_samples
from edlc.teachers.factory import DP_PRESETS, SCHEDULES, build_teacher

CAP, FLOOR = SCHEDULES["dp"].cap, SCHEDULES["dp"].floor


def exact_moves(model) -> Samples:
    """One move on every edge of the model at exactly the model's cost (error 0)."""
    return Samples.build(model.src, model.indices, model.cost)


def failures(model) -> Samples:
    """Two edges of the model found missing: every sample a failure (plan error 1, ratio inf)."""
    return Samples.build(model.src[:2], model.indices[:2], [100.0, 100.0], failed=True)


def feed(teacher, batches) -> list[float]:
    eps = []
    for e, batch in enumerate(batches, start=2):
        teacher.learn(batch)
        teacher.begin_episode(e)
        eps.append(teacher.epsilon)
    return eps


@pytest.fixture
def teachers():
    g = tiny_graph()
    out = {}
    for kind, p in DP_PRESETS.items():
        t = DPTeacher(
            g, name=kind, schedule=p.schedule, replan_every=p.replan_every, decision_ids=DECISIONS
        )
        t.begin_episode(1)
        out[kind] = t
    return out


def test_calm_then_catastrophe_by_hand(teachers):
    g = tiny_graph()
    calm = [exact_moves(g)] * 3
    for t in teachers.values():
        assert feed(t, calm)[-1] == FLOOR  # converged: exploitation only

    def storm(kind: str) -> list[float]:
        t = teachers[kind]
        return [feed(t, [failures(t.model)])[-1] for _ in range(4)]

    black, red, pinned = storm("dp-black"), storm("dp-red"), storm("dp")
    # only model edges found missing: plan error 1, each episode multiplies epsilon by k
    np.testing.assert_allclose(black, [3 * FLOOR, 9 * FLOOR, 27 * FLOOR, CAP])
    np.testing.assert_allclose(red, [10 * FLOOR, CAP, CAP, CAP])
    assert pinned == [FLOOR] * 4  # the original's quirk: pinned at the floor forever
    # calm again: both fall back (one exact update takes them to the floor)
    for kind in ("dp-black", "dp-red"):
        assert feed(teachers[kind], [exact_moves(teachers[kind].model)])[-1] == FLOOR


@settings(max_examples=80, deadline=None)
@given(
    eps=st.floats(0.01, 0.8),
    error=st.floats(0.0, 5.0),
    k=st.floats(0.5, 30.0),
)
def test_plan_schedule_is_the_clipped_rule(eps, error, k):
    s = EpsilonSchedule(k=k, pin_at_floor=False, error="plan")
    expected = min(CAP, max(FLOOR, k * eps * error**0.6))
    assert s.step(eps, error) == pytest.approx(expected, rel=1e-12, abs=1e-300)


def test_red_answers_the_same_error_with_more_exploration_than_black():
    black, red = SCHEDULES["dp-black"], SCHEDULES["dp-red"]
    for error in (0.005, 0.03, 0.1, 0.3, 1.0):
        for eps in (0.01, 0.05, 0.2):
            assert red.step(eps, error) >= black.step(eps, error)
    # black holds epsilon for errors below 3^(-1/0.6) = 16%, red only below 10^(-1/0.6) = 2%
    assert black.step(0.1, 0.15) < 0.1 < red.step(0.1, 0.15)


@settings(max_examples=60, deadline=None)
@given(
    n_fail=st.integers(0, 6),
    noise=st.lists(st.floats(-50.0, 50.0), min_size=0, max_size=12),
    new_edges=st.integers(0, 3),
)
def test_plan_error_is_finite_and_ignores_discovered_edges(n_fail, noise, new_edges):
    g = tiny_graph()
    k = min(len(noise), g.n_edges)
    src, dst = g.src[:k], g.indices[:k]
    cost = np.maximum(g.cost[:k] + np.asarray(noise[:k]), 0.0)
    moves = Samples.build(src, dst, cost)
    missing = [(u, v) for u in range(g.n_nodes) for v in range(g.n_nodes) if u != v]
    missing = [(u, v) for u, v in missing if g.edge_index(u, v) < 0]
    found = Samples.build(
        [u for u, _ in missing[:new_edges]], [v for _, v in missing[:new_edges]], [5.0] * new_edges
    )
    u, v = int(g.src[-1]), int(g.indices[-1])  # a model edge, found missing n_fail times
    fails = Samples.build([u] * n_fail, [v] * n_fail, [100.0] * n_fail, failed=True)
    batch = Samples.concat([moves, found, fails])
    _, _, stats = fold_samples(g, np.ones(g.n_edges), batch)
    if not len(batch):
        assert np.isnan(stats.plan_error)
        return
    assert np.isfinite(stats.plan_error) and stats.plan_error >= 0
    # discovered edges do not count: the same error without them
    if k and new_edges:
        _, _, alone = fold_samples(g, np.ones(g.n_edges), Samples.concat([moves, fails]))
        assert stats.plan_error == pytest.approx(alone.plan_error)
    if k == 0 and n_fail:  # only failures (and new edges): error 1, however many reports
        assert stats.plan_error == pytest.approx(1.0)
    if n_fail > 1:  # one edge missing counts once: later reports are on an edge already dropped
        _, _, once = fold_samples(
            g, np.ones(g.n_edges), Samples.concat([moves, found, fails.select(np.arange(1))])
        )
        assert stats.plan_error == pytest.approx(once.plan_error)
    if n_fail or new_edges:
        assert np.isinf(stats.ratio)  # the original ratio is infinite here


def test_black_replans_within_the_episode_and_red_does_not(teachers):
    g = tiny_graph()
    for kind in ("dp-black", "dp-red"):
        t = teachers[kind]
        t.begin_episode(2)
        changed = []
        for tick in range(25):
            if tick in (3, 13):
                t.learn(Samples.build([0], [1], [float(g.cost[g.edge_index(0, 1)]) * 3]))
            changed.append(t.begin_tick())
        expected = [i in (10, 20) for i in range(25)] if kind == "dp-black" else [False] * 25
        assert changed == expected
        before = t.epsilon
        t.begin_episode(3)  # epsilon moves only here, on the whole episode's error
        if kind == "dp-black":
            assert t.last_update.n_samples == 2 and t.epsilon != before


def test_replanning_teacher_survives_a_snapshot_mid_episode(teachers):
    g = tiny_graph()
    t = teachers["dp-black"]
    for tick in range(12):
        if tick == 2:
            t.learn(Samples.build([0], [1], [99.0]))
        t.begin_tick()
    t.observe_delivery(120.0, 30)
    clone = build_teacher(
        "dp-black",
        true_graph=g,
        teacher_map=g,
        pickup_reward=10.0,
        dropoff_reward=10000.0,
        decision_ids=DECISIONS,
    )
    clone.load_state_dict(t.state_dict())
    assert clone.replan_every == 10 and clone.advertise() == t.advertise()
    for teacher in (t, clone):
        teacher.learn(Samples.build([1], [0], [7.0]))
        teacher.begin_episode(3)
    assert clone.epsilon == t.epsilon and clone.model_error == t.model_error
    assert clone.plan().digest() == t.plan().digest()


DAMAGE_AFTER = 12  # calm episodes, enough for both to reach the floor first


@pytest.fixture(scope="module")
def catastrophe(tmp_path_factory):
    sc = load_scenario(
        "small",
        {
            "episodes": DAMAGE_AFTER + 3,
            "ticks": 100,
            "seed": 0,
            "damage": [
                {"after_episode": DAMAGE_AFTER, "p_delete": 0.5, "p_add": 0.1, "cost_noise": 0.5}
            ],
        },
    )
    path = tmp_path_factory.mktemp("eager") / "cat.mcap"
    run(RunConfig(scenario=sc, teachers=("dp-black", "dp-red", "dp")), path)
    ep = read_run(path, topics=["/episodes"]).frame("/episodes")
    assert set(ep["swarm"]) == {0, 1, 2}  # one swarm per teacher
    return {
        v: ep.pivot(index="episode", columns="teacher", values=v)
        for v in ("epsilon", "failures", "model_error")
    }


def test_recorded_epsilons_around_the_catastrophe(catastrophe):
    eps, err = catastrophe["epsilon"], catastrophe["model_error"]
    before, first = DAMAGE_AFTER + 1, DAMAGE_AFTER + 2
    # epsilon at episode e comes from the samples of e - 1: `before` still saw the old world
    assert (eps.loc[before] < 0.05).all()  # all converged before the damage
    assert (catastrophe["failures"].loc[before] > 20).all()  # the damage shows at once
    # the plan error is finite and bounded; the original ratio is infinite
    assert np.isfinite(err.loc[first, ["dp-black", "dp-red"]]).all()
    assert np.isinf(err.loc[first, "dp"])
    assert eps.loc[first, "dp"] == FLOOR  # pinned
    # red answers the damage with more exploration than black
    assert eps.loc[first, "dp-red"] > eps.loc[first, "dp-black"]
    assert eps.loc[first, "dp-red"] > eps.loc[before, "dp-red"]
