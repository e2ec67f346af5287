"""The oracle teacher: true map, epsilon 0, never learns, stale after damage unless told."""

import math

import numpy as np
import pytest

from edlc.sim.generate import damage, generate_graph
from edlc.sim.rescue.samples import Samples
from edlc.teachers.base import Teacher, TeacherError
from edlc.teachers.dp import DPTeacher
from edlc.teachers.oracle import OracleTeacher
from edlc.teachers.plan import compare_plans, compute_plan


@pytest.fixture(scope="module")
def world():
    return generate_graph(50, np.random.default_rng(2))


def moves(graph, idx):
    return Samples.build(graph.src[idx], graph.dst[idx], graph.cost[idx], robot=0, tick=0)


def test_oracle_plans_on_the_true_map(world):
    oracle = OracleTeacher(world, pickup_reward=1.0, dropoff_reward=2.0)
    assert isinstance(oracle, Teacher)
    plan = oracle.plan()
    assert plan.epsilon == 0.0 and oracle.epsilon == 0.0 and plan.teacher == "oracle"
    ref = compute_plan(world, teacher="oracle", pickup_reward=1.0, dropoff_reward=2.0)
    assert plan.digest() == ref.digest()


def test_oracle_never_learns_but_measures_its_error(world):
    oracle = OracleTeacher(world)
    plan = oracle.plan()
    oracle.learn(moves(world, np.arange(20)))
    oracle.begin_episode(1)
    assert oracle.plan() is plan
    assert oracle.model_error == 0.0 and oracle.last_update.n_samples == 20
    oracle.begin_episode(2)
    assert math.isnan(oracle.model_error)
    oracle.learn(Samples.build(0, 1, 100.0, failed=True))
    oracle.begin_episode(3)
    assert oracle.model_error == math.inf and oracle.epsilon == 0.0
    assert oracle.model is world and oracle.plan() is plan


def test_oracle_goes_stale_after_damage_unless_told(world):
    oracle = OracleTeacher(world)
    hit = damage(world, np.random.default_rng(3), 0.5, 0.1, 0.5)
    truth = compute_plan(hit, teacher="oracle")
    assert compare_plans(truth, oracle.plan()).different_choices > 0
    oracle.learn(moves(hit, np.arange(hit.n_edges)))
    oracle.begin_episode(26)
    assert oracle.model_error == math.inf  # it sees edges its map lacks
    oracle.tell(hit, episode=26)
    assert compare_plans(truth, oracle.plan()).different_choices == 0
    assert oracle.plan().serial == 1 and oracle.plan().episode == 26
    with pytest.raises(TeacherError):
        oracle.tell(generate_graph(10, np.random.default_rng(0)))


def test_oracle_state_dict_round_trip(world):
    oracle = OracleTeacher(world, name="blue", decision_ids=("a", "b"))
    oracle.tell(world, episode=3)
    clone = OracleTeacher(generate_graph(50, np.random.default_rng(9)))
    clone.load_state_dict(oracle.state_dict())
    assert clone.name == "blue" and clone.plan().digest() == oracle.plan().digest()
    with pytest.raises(TeacherError, match="not an oracle"):
        clone.load_state_dict(DPTeacher(world).state_dict())
