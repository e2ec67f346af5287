"""Eagerness to explore again after a catastrophe: dp-black at once, dp-red at most 3x a step.

First with the teachers built by hand and fed samples (exact moves until epsilon sits at the
floor, then failures: the catastrophe), then in a recorded run with a catastrophic damage event
and one swarm per teacher.
"""

from __future__ import annotations

import numpy as np
import pytest
from school_helpers import DECISIONS, tiny_graph

from edlc.experiment import RunConfig, run
from edlc.record import read_run
from edlc.sim.rescue.samples import Samples
from edlc.sim.scenario import load_scenario
from edlc.teachers.dp import DPTeacher
from edlc.teachers.factory import SCHEDULES

CAP, FLOOR = SCHEDULES["dp"].cap, SCHEDULES["dp"].floor


def exact_moves(model) -> Samples:
    """One move on every edge of the model at exactly the model's cost (ratio 0)."""
    return Samples.build(model.src, model.indices, model.cost)


def failures(model) -> Samples:
    """Planned hops that do not exist (any failure makes the ratio infinite)."""
    return Samples.build([0, 3], [1, 2], [100.0, 100.0], failed=True)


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
    for kind in ("dp", "dp-black", "dp-red"):
        t = DPTeacher(g, name=kind, schedule=SCHEDULES[kind], decision_ids=DECISIONS)
        t.begin_episode(1)
        out[kind] = t
    return out


def test_calm_then_catastrophe_by_hand(teachers):
    g = tiny_graph()
    calm = [exact_moves(g)] * 3
    for t in teachers.values():
        assert feed(t, calm)[-1] == FLOOR  # converged: exploitation only
    storm = [failures(g)] * 4
    black = feed(teachers["dp-black"], storm)
    red = feed(teachers["dp-red"], storm)
    pinned = feed(teachers["dp"], storm)
    assert black == [CAP] * 4  # eager: back to full exploration within one update
    np.testing.assert_allclose(red, [3 * FLOOR, 9 * FLOOR, 27 * FLOOR, CAP])  # cautious
    assert pinned == [FLOOR] * 4  # the original's quirk: pinned at the floor forever
    # calm again: both fall back (one exact update takes them to the floor)
    for kind in ("dp-black", "dp-red"):
        assert feed(teachers[kind], [exact_moves(teachers[kind].model)])[-1] == FLOOR


def test_red_never_rises_more_than_threefold_per_update(teachers):
    g = tiny_graph()
    red = teachers["dp-red"]
    feed(red, [exact_moves(g)] * 2)
    prev = red.epsilon
    for batch in [failures(g), exact_moves(red.model), failures(g), failures(g), failures(g)]:
        now = feed(red, [batch])[-1]
        assert now <= 3 * prev + 1e-15
        prev = now


DAMAGE_AFTER = 12  # calm episodes, enough for both to reach the floor first: with seed 0 the
# last failures in the old world come in episode 6, and the floor is 4 episodes from the cap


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
    run(RunConfig(scenario=sc, teachers=("dp-black", "dp-red")), path)
    ep = read_run(path, topics=["/episodes"]).frame("/episodes")
    assert set(ep["swarm"]) == {0, 1}  # one swarm per teacher
    return {
        v: ep.pivot(index="episode", columns="teacher", values=v)
        for v in ("epsilon", "failures", "model_error")
    }


def test_recorded_epsilons_around_the_catastrophe(catastrophe):
    eps, fails = catastrophe["epsilon"], catastrophe["failures"]
    before, first, second = DAMAGE_AFTER + 1, DAMAGE_AFTER + 2, DAMAGE_AFTER + 3
    # epsilon at episode e comes from the samples of e - 1: `before` still saw the old world
    assert (fails.loc[DAMAGE_AFTER - 2 : DAMAGE_AFTER] == 0).all().all()
    assert (eps.loc[before] < 0.05).all()  # both converged before the damage
    assert (fails.loc[before] > 50).all()  # the damage shows in the first episode after it
    assert eps.loc[first, "dp-black"] == CAP  # eager: at once
    assert eps.loc[first, "dp-red"] <= 3 * eps.loc[before, "dp-red"] + 1e-12
    assert eps.loc[first, "dp-red"] < 0.25 * eps.loc[first, "dp-black"]
    assert eps.loc[second, "dp-red"] <= 9 * eps.loc[before, "dp-red"] + 1e-12
    assert eps.loc[second, "dp-red"] < eps.loc[second, "dp-black"]
    assert np.isinf(catastrophe["model_error"].loc[first]).all()
