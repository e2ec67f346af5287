"""The DP teacher: the original epsilon schedule, learning, plans, snapshots."""

import io
import math

import numpy as np
import pytest
from hypothesis import given, settings
from teacher_helpers import nx_cost_to, small_graphs, walk_cost

from edlc.sim.generate import generate_graph, teacher_map
from edlc.sim.graph import NavGraph
from edlc.sim.rescue.samples import Samples
from edlc.teachers.base import Teacher, TeacherError
from edlc.teachers.dp import DPTeacher, EpsilonSchedule
from edlc.teachers.oracle import OracleTeacher
from edlc.teachers.plan import compare_plans

INF = math.inf

# eps <- min(0.8, 25 * eps * ratio ** 0.6) while eps > 0.01; eps * eps without samples;
# once eps <= 0.01 at an episode start: 0.01 forever (values computed from the formula).
PINNED = [
    (0.999999999, None, 0.999999999**2),
    (0.5, INF, 0.8),
    (0.5, 0.001, 25 * 0.5 * 0.001**0.6),  # 0.19811164905763923
    (0.8, 0.5, 0.8),  # 13.2 capped
    (0.05, 1e-4, 25 * 0.05 * 1e-4**0.6),  # 0.004976...: undershoots the floor once
    (0.004976339631918717, 10.0, 0.01),  # pinned
    (0.01, INF, 0.01),  # pinned even on new error
    (0.3, 0.0, 0.0),
    (0.0, 0.5, 0.01),
]
UNPINNED = [
    (0.05, 1e-4, 0.01),  # clamped at the floor
    (0.01, INF, 0.8),  # rises again on new error
    (0.01, 0.01, 25 * 0.01 * 0.01**0.6),  # 0.015773933612004833
    (0.01, 1e-6, 0.01),
    (0.012, None, 0.01),
]


@pytest.mark.parametrize(("eps", "ratio", "expected"), PINNED)
def test_original_schedule_with_pinning(eps, ratio, expected):
    assert EpsilonSchedule().step(eps, ratio) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(("eps", "ratio", "expected"), UNPINNED)
def test_schedule_without_pinning(eps, ratio, expected):
    assert EpsilonSchedule(pin_at_floor=False).step(eps, ratio) == pytest.approx(expected)


def test_schedule_sequence_from_the_original_start():
    s = EpsilonSchedule()
    assert (s.k, s.a, s.cap, s.floor, s.initial, s.pin_at_floor) == (
        25.0,
        0.6,
        0.8,
        0.01,
        0.999999999,
        True,
    )
    eps, seen = s.initial, []
    for ratio in [None, INF, 0.5, 0.01, 0.001, 1e-4, 1e-5, INF, 0.5]:
        eps = s.step(eps, ratio)
        seen.append(eps)
    expected = [
        0.9999999980000001,
        0.8,
        0.8,
        0.8,
        0.31697863849222274,
        0.03154786722400967,
        0.0007886966806002419,
        0.01,
        0.01,
    ]
    assert seen == pytest.approx(expected, rel=1e-12)


def square_world() -> NavGraph:
    coords = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
    src = [0, 1, 1, 2, 2, 3, 3, 0]
    dst = [1, 0, 2, 1, 3, 2, 0, 3]
    return NavGraph.from_edges(src, dst, [10.0] * 8, coords, home=0, sites=[2])


def all_edges(graph: NavGraph, repeat: int = 1) -> Samples:
    idx = np.tile(np.arange(graph.n_edges), repeat)
    return Samples.build(
        graph.src[idx], graph.dst[idx], graph.cost[idx], robot=0, tick=np.arange(idx.size)
    )


def test_dp_teacher_is_a_teacher():
    teacher = DPTeacher(square_world())
    assert isinstance(teacher, Teacher)
    assert teacher.name == "dp" and teacher.epsilon == 0.999999999
    assert math.isnan(teacher.model_error) and teacher.last_update is None
    plan = teacher.plan()
    assert plan.serial == 0 and plan.epsilon == teacher.epsilon and plan.teacher == "dp"


def test_begin_episode_folds_samples_and_recomputes():
    world = square_world()
    wrong = world.with_edges(
        np.array([0, 1, 2, 3, 0]),
        np.array([1, 2, 3, 0, 2]),
        np.array([10.0, 10.0, 10.0, 10.0, 1.0]),
    )  # a shortcut 0->2
    teacher = DPTeacher(wrong, pickup_reward=10.0, dropoff_reward=100.0)
    first = teacher.plan()
    assert first.hop(2, 0) == 2
    teacher.begin_episode(1)  # no samples yet: eps squared, plan recomputed
    assert teacher.epsilon == pytest.approx(0.999999999**2)
    assert teacher.plan().serial == 1 and teacher.plan().episode == 1
    teacher.learn(Samples.build(0, 2, 100.0, failed=True, robot=3, tick=5))
    teacher.learn(all_edges(world))
    assert teacher.n_pending == 9
    teacher.begin_episode(2)
    stats = teacher.last_update
    assert (stats.n_samples, stats.n_failures, stats.n_moves) == (9, 1, 8)
    assert stats.n_deleted_edges == 1 and stats.n_new_edges == 4
    assert stats.model_error == INF and teacher.epsilon == 0.8
    assert not teacher.model.has_edge(0, 2)
    assert set(zip(teacher.model.src.tolist(), teacher.model.dst.tolist(), strict=True)) == set(
        zip(world.src.tolist(), world.dst.tolist(), strict=True)
    )
    assert teacher.plan().hop(2, 0) in (1, 3)
    assert teacher.plan().expected_damage == 40.0
    assert teacher.plan().expected_reward == 70.0
    assert teacher.n_pending == 0


def test_converges_to_the_oracle_plan():
    rng = np.random.default_rng(0)
    world = generate_graph(60, rng)
    tm = teacher_map(world, rng)
    oracle = OracleTeacher(world)
    teacher = DPTeacher(tm)
    assert compare_plans(oracle.plan(), teacher.plan()).different_choices > 0
    # students report every real edge many times, and every map edge that is not real fails
    edges = zip(tm.src.tolist(), tm.dst.tolist(), strict=True)
    fake = [(u, v) for u, v in edges if not world.has_edge(u, v)]
    teacher.learn(Samples.build([u for u, _ in fake], [v for _, v in fake], 100.0, failed=True))
    teacher.learn(all_edges(world, repeat=200))
    teacher.begin_episode(1)
    div = compare_plans(oracle.plan(), teacher.plan())
    assert div.reachability_mismatch == 0
    assert (
        div.cost_difference
        < 0.05 * oracle.plan().cost_to_target[np.isfinite(oracle.plan().cost_to_target)].sum()
    )
    # and with exact samples on known edges only, the error is small and finite
    teacher.learn(all_edges(world))
    teacher.begin_episode(2)
    assert 0 <= teacher.model_error < 0.05


@settings(max_examples=40, deadline=None)
@given(small_graphs(min_nodes=2, max_nodes=6))
def test_dp_plan_matches_networkx(graph):
    plan = DPTeacher(graph).plan()
    for k, t in enumerate(plan.targets.tolist()):
        ref = nx_cost_to(graph, t)
        assert np.allclose(plan.cost_to_target[k], ref)
        for u in range(graph.n_nodes):
            if u != t:
                assert walk_cost(graph, plan.next_hop[k], u, t) == pytest.approx(ref[u])


def test_state_dict_round_trip_through_npz():
    rng = np.random.default_rng(4)
    world = generate_graph(40, rng)
    teacher = DPTeacher(
        teacher_map(world, rng),
        name="red",
        schedule=EpsilonSchedule(k=10, pin_at_floor=False),
        decision_ids=("robot/move",),
    )
    teacher.learn(all_edges(world))
    teacher.begin_episode(1)
    teacher.learn(all_edges(world).select(np.arange(5)))  # pending
    buf = io.BytesIO()
    np.savez(buf, **teacher.state_dict())
    buf.seek(0)
    loaded = dict(np.load(buf))
    clone = DPTeacher(world)
    clone.load_state_dict(loaded)
    assert clone.name == "red" and clone.schedule == teacher.schedule
    assert clone.plan().digest() == teacher.plan().digest()
    assert clone.model == teacher.model and clone.epsilon == teacher.epsilon
    assert np.array_equal(clone.occurrences, teacher.occurrences)
    assert clone.n_pending == 5 and clone.last_update == teacher.last_update
    assert "robot/move" in clone.plan().decisions
    clone.begin_episode(2)
    teacher.begin_episode(2)
    assert clone.plan().digest() == teacher.plan().digest()


def test_load_wrong_snapshot_raises():
    teacher = DPTeacher(square_world())
    with pytest.raises(TeacherError, match="not a DP teacher"):
        teacher.load_state_dict(OracleTeacher(square_world()).state_dict())
    state = teacher.state_dict()
    del state["occurrences"]
    with pytest.raises(TeacherError, match="occurrences"):
        teacher.load_state_dict(state)
