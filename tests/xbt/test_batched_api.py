"""The batched evaluator's API: subsets, leaf output validation, Q-tables, tracing, auto path."""

from __future__ import annotations

import numpy as np
import pytest

from edlc.testing.scripted import ScriptWorld, leaf_roles, registry_for
from edlc.xbt import (
    Action,
    BatchedEvaluator,
    Condition,
    ExternalChoice,
    LeafRegistry,
    ListTracer,
    QChoice,
    Sequence,
    Status,
    TraceRecord,
    XbtError,
    make_evaluator,
)

S, F, R = Status.SUCCEEDED, Status.FAILED, Status.RUNNING


def _seq_world(n):
    tree = Sequence((Action("a"), Action("b")))
    world = ScriptWorld.from_lists({"a": [1.0] * 4, "b": [(R, 2.0), 3.0] * 2}, n_agents=n)
    return tree, world, BatchedEvaluator(tree, registry_for(leaf_roles(tree)), n)


def test_ticking_a_subset_leaves_the_others_inactive_and_their_memory_alone():
    _, world, ev = _seq_world(4)
    st, rw = ev.tick(world)
    assert st.tolist() == [R] * 4 and rw.tolist() == [3.0] * 4
    st, rw = ev.tick(world, np.array([1, 3]))
    assert st.tolist() == [0, S, 0, S] and rw.tolist() == [0.0, 3.0, 0.0, 3.0]
    st, rw = ev.tick(world)  # agents 0 and 2 resume at b; 1 and 3 start again
    assert st.tolist() == [S, R, S, R] and rw.tolist() == [3.0, 3.0, 3.0, 3.0]
    assert world.calls["a"].tolist() == [1, 2, 1, 2]
    st, _ = ev.tick(world, [])
    assert st.tolist() == [0] * 4


@pytest.mark.parametrize("agents", [[2, 1], [0, 0], [-1], [4], [[0, 1]]])
def test_agents_must_be_strictly_ascending_valid_ids(agents):
    _, world, ev = _seq_world(4)
    with pytest.raises(XbtError, match="strictly ascending"):
        ev.tick(world, np.array(agents))


def test_reset_makes_nodes_idle():
    _, world, ev = _seq_world(2)
    ev.tick(world)
    ev.reset(np.array([0]))
    st, rw = ev.tick(world)  # agent 0 restarts at a, agent 1 resumes at b
    assert st.tolist() == [S, S] and rw.tolist() == [4.0, 3.0]
    assert world.calls["a"].tolist() == [2, 1]


def _registry(action=None, condition=None, generator=None, key=None):
    reg = LeafRegistry()
    reg.add("action", "a", batched=action or (lambda ctx, ag: (np.ones(len(ag)), np.ones(len(ag)))))
    reg.add("condition", "c", batched=condition or (lambda ctx, ag: np.ones(len(ag), bool)))
    reg.add("generator", "g", batched=generator or (lambda ctx, ag: (np.arange(len(ag) + 1), ag)))
    reg.add("key", "k", batched=key or (lambda ctx, ag: np.zeros(len(ag), np.int64)))
    reg.add("action", "go", batched=lambda ctx, ag, args: (np.ones(len(ag)), args * 1.0))
    return reg


@pytest.mark.parametrize(
    ("registry", "message"),
    [
        (_registry(action=lambda ctx, ag: (np.ones(1), np.ones(len(ag)))), "shape"),
        (_registry(action=lambda ctx, ag: (np.zeros(len(ag)), np.ones(len(ag)))), "invalid status"),
        (_registry(action=lambda ctx, ag: (np.full(len(ag), 4), np.ones(len(ag)))), "status"),
        (_registry(condition=lambda ctx, ag: np.ones(len(ag) + 1, bool)), "condition"),
        (_registry(generator=lambda ctx, ag: (np.arange(len(ag)), ag)), "offsets"),
        (_registry(generator=lambda ctx, ag: (np.arange(len(ag) + 1) * 2, ag)), "malformed CSR"),
        (_registry(key=lambda ctx, ag: -np.ones(len(ag), np.int64)), ">= 0"),
    ],
)
def test_bad_batched_leaf_outputs_are_reported_with_the_node(registry, message):
    tree = Sequence((Condition("c"), Action("a"), QChoice("g", Action("go"), "k", epsilon=0.0)))
    ev = BatchedEvaluator(tree, registry, 3)
    with pytest.raises(XbtError, match=message) as err:
        ev.tick(None)
    assert "node root/" in str(err.value)


def test_q_table_grows_on_demand_and_can_be_sized_up_front():
    reg = _registry(generator=lambda ctx, ag: (np.arange(len(ag) + 1), ag * 5))
    tree = QChoice("g", Action("go"), "k", epsilon=0.0, alpha=1.0, initial=-1.0)
    ev = BatchedEvaluator(tree, reg, 3)
    ev.tick(None)
    table = ev.q_table("root")
    assert table.values.shape[2] >= 11  # candidate 10 fits
    assert table.values[2, 0, 10] == 10.0 and table.values[1, 0, 5] == 5.0
    assert table.values[0, 0, 1] == -1.0  # unseen: initial
    sized = BatchedEvaluator(tree, reg, 3, q_shape={"root": (4, 16)})
    assert sized.q_table("root").values.shape == (3, 4, 16)
    with pytest.raises(XbtError, match="q_shape names no q_choice"):
        BatchedEvaluator(tree, reg, 3, q_shape={"root/0": (1, 1)})
    with pytest.raises(XbtError, match="not a q_choice"):
        ev.q_table("root/0")


def test_reset_learning_resets_q():
    reg = _registry()
    tree = QChoice("g", Action("go"), "k", epsilon=0.0, alpha=1.0)
    ev = BatchedEvaluator(tree, reg, 3)
    ev.tick(None)
    assert ev.q_table("root").values[2, 0, 2] == 2.0
    ev.reset(learning=True)
    assert not ev.q_table("root").values.any()


def test_reference_only_leaves_run_per_agent_on_ctx_agent_views():
    tree = Sequence((Condition("c"), ExternalChoice("g", Action("go"))))
    roles = leaf_roles(tree)
    world = ScriptWorld.random(roles, 5, seed=3)
    ref_world = ScriptWorld.random(roles, 5, seed=3)
    ev = BatchedEvaluator(tree, registry_for(roles, batched=()), 5)
    both = BatchedEvaluator(tree, registry_for(roles), 5)
    for _ in range(4):
        a, b = ev.tick(world), both.tick(ref_world)
        assert a[0].tolist() == b[0].tolist() and a[1].tolist() == b[1].tolist()


class _Batches:
    def __init__(self):
        self.calls = []

    def record_batch(self, node_id, agents, status, reward):
        self.calls.append((node_id, agents.tolist(), status.tolist(), reward.tolist()))


def test_batch_tracer_gets_one_call_per_node_call_and_a_list_tracer_expands_it():
    tree = Sequence((Action("a"), Action("b")))
    world = ScriptWorld.from_lists({"a": [1.0], "b": [(R, 2.0)]}, n_agents=2)
    batches = _Batches()
    BatchedEvaluator(tree, registry_for(leaf_roles(tree)), 2, tracer=batches).tick(world)
    assert batches.calls == [
        ("root/0", [0, 1], [S, S], [1.0, 1.0]),
        ("root/1", [0, 1], [R, R], [2.0, 2.0]),
        ("root", [0, 1], [R, R], [3.0, 3.0]),
    ]
    world = ScriptWorld.from_lists({"a": [1.0], "b": [(R, 2.0)]}, n_agents=2)
    tracer = ListTracer()
    BatchedEvaluator(tree, registry_for(leaf_roles(tree)), 2, tracer=tracer).tick(world)
    assert tracer.by_agent()[:3] == [
        TraceRecord(0, "root/0", S, 1.0),
        TraceRecord(0, "root/1", R, 2.0),
        TraceRecord(0, "root", R, 3.0),
    ]


class _Visits:
    def __init__(self):
        self.records = []

    def record(self, agent, node_id, status, reward):
        self.records.append((agent, node_id, status, reward))


def test_a_per_visit_tracer_is_adapted():
    tree = Action("a")
    world = ScriptWorld.from_lists({"a": [1.0]}, n_agents=2)
    visits = _Visits()
    BatchedEvaluator(tree, registry_for(leaf_roles(tree)), 2, tracer=visits).tick(world)
    assert visits.records == [(0, "root", S, 1.0), (1, "root", S, 1.0)]
    with pytest.raises(TypeError, match="not a tracer"):
        BatchedEvaluator(tree, registry_for(leaf_roles(tree)), 2, tracer=object())


def test_auto_mode_picks_by_size_and_leaf_forms():
    tree = Sequence((Action("a"), Action("b")))
    roles = leaf_roles(tree)
    assert make_evaluator(tree, registry_for(roles), 2).mode == "reference"
    assert make_evaluator(tree, registry_for(roles), 500).mode == "batched"
    assert make_evaluator(tree, registry_for(roles), 2, threshold=1).mode == "batched"
    batched_only = LeafRegistry()
    for name in roles:
        batched_only.add("action", name, batched=lambda ctx, ag: None)
    assert make_evaluator(tree, batched_only, 2).mode == "batched"
    with pytest.raises(XbtError, match="mode"):
        make_evaluator(tree, registry_for(roles), 2, mode="fast")


def test_construction_errors():
    tree = Sequence((Action("a"),))
    with pytest.raises(XbtError, match="n_agents"):
        BatchedEvaluator(tree, registry_for(leaf_roles(tree)), 0)
    reg = _registry()
    with pytest.raises(XbtError, match="pass rng"):
        BatchedEvaluator(QChoice("g", Action("go"), "k"), reg, 2)


def test_reference_only_generators_may_yield_any_candidates():
    reg = LeafRegistry()
    reg.add("generator", "g", lambda s: [("a", s), ("b", s)] if s % 2 else [1.5])
    reg.add("action", "go", lambda s, c: (F, 1.0) if isinstance(c, tuple) and c[0] == "a" else 2.0)

    class Ctx:
        def agent(self, i):
            return i

    tree = ExternalChoice("g", Action("go"))
    st, rw = BatchedEvaluator(tree, reg, 4).tick(Ctx())
    assert st.tolist() == [S, S, S, S]
    assert rw.tolist() == [2.0, 3.0, 2.0, 3.0]


def test_batched_q_choice_learns_the_best_arm_for_every_agent():
    means = np.array([0.0, 2.0, 0.5, 1.0])
    noise = np.random.default_rng(7)
    reg = LeafRegistry()
    reg.add(
        "generator",
        "arms",
        batched=lambda ctx, ag: (np.arange(len(ag) + 1) * 4, np.tile(np.arange(4), len(ag))),
    )
    reg.add("key", "here", batched=lambda ctx, ag: np.zeros(len(ag), np.int64))
    reg.add(
        "action",
        "pull",
        batched=lambda ctx, ag, arm: (np.ones(len(ag)), means[arm] + noise.normal(0, 0.5, len(ag))),
    )
    tree = QChoice("arms", Action("pull"), "here", epsilon=0.1, alpha=0.1)
    ev = BatchedEvaluator(tree, reg, 20, np.random.default_rng(3))
    for _ in range(1200):
        ev.tick(None)
    q = ev.q_table("root").values[:, 0, :4]
    assert (q.argmax(axis=1) == 1).all()
