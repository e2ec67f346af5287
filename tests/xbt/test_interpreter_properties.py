"""Property tests of the reference interpreter on random trees of scripted leaves."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from xbt_engine_trees import engine_trees

from edlc.testing.scripted import ScriptWorld, leaf_roles, registry_for
from edlc.xbt import (
    Action,
    Condition,
    DictState,
    Interpreter,
    LeafRegistry,
    ListTracer,
    Plan,
    QChoice,
    Sequence,
    Status,
)
from edlc.xbt._tree import index_tree
from edlc.xbt.nodes import Action as ActionNode
from edlc.xbt.nodes import Condition as ConditionNode

trees = engine_trees(max_nodes=14)


def _run(tree, n, ticks, seed):
    """Tick ``n`` agents ``ticks`` times; yield (interp, world, records of the tick)."""
    roles = leaf_roles(tree)
    world = ScriptWorld.random(roles, n, seed)
    tracer = ListTracer()
    interp = Interpreter(tree, registry_for(roles), np.random.default_rng(seed), tracer)
    for _ in range(ticks):
        tracer.clear()
        results = interp.tick_many([world.agent(a) for a in range(n)])
        yield interp, world, list(tracer.records), results


@settings(max_examples=150, deadline=None)
@given(tree=trees, n=st.integers(1, 4), ticks=st.integers(1, 8), seed=st.integers(0, 2**32 - 1))
def test_a_nodes_reward_is_the_sum_of_its_ticked_childrens_rewards(tree, n, ticks, seed):
    parents = {}
    indexed = index_tree(tree)
    for i, kids in enumerate(indexed.children):
        for c in kids:
            parents[indexed.ids[c]] = indexed.ids[i]
    for _, _, records, results in _run(tree, n, ticks, seed):
        pending: dict[tuple[int, str], float] = defaultdict(float)
        for rec in records:  # post-order: children come before their parent
            if indexed.nodes[indexed.ids.index(rec.node_id)].children:
                assert rec.reward == pending.pop((rec.agent, rec.node_id), 0.0), rec
            if rec.node_id in parents:
                pending[(rec.agent, parents[rec.node_id])] += rec.reward
        assert not pending  # every visited child's parent was visited too
        roots = [r for r in records if r.node_id == indexed.ids[0]]
        assert [(r.status, r.reward) for r in roots] == [tuple(x) for x in results]


@settings(max_examples=150, deadline=None)
@given(tree=trees, n=st.integers(1, 3), ticks=st.integers(1, 8), seed=st.integers(0, 2**32 - 1))
def test_virtual_ticks_never_touch_the_real_state(tree, n, ticks, seed):
    # every real call of a leaf is a traced visit; virtual (plan-ranking) calls leave no trace
    # and must not have advanced the real scripts (halt records, status INACTIVE, are no calls)
    indexed = index_tree(tree)
    visits: dict[tuple[str, int], int] = defaultdict(int)
    world = None
    for _, tick_world, records, _ in _run(tree, n, ticks, seed):
        world = tick_world
        for rec in records:
            node = indexed.nodes[indexed.ids.index(rec.node_id)]
            if isinstance(node, ActionNode | ConditionNode) and rec.status != Status.INACTIVE:
                visits[(node.leaf, rec.agent)] += 1
    assert world is not None
    for _, node in zip(indexed.ids, indexed.nodes, strict=True):
        if isinstance(node, ActionNode | ConditionNode):
            for a in range(n):
                assert world.calls[node.leaf][a] == visits[(node.leaf, a)], node.leaf


@settings(max_examples=150, deadline=None)
@given(tree=trees, n=st.integers(1, 3), ticks=st.integers(1, 8), seed=st.integers(0, 2**32 - 1))
def test_a_finished_node_leaves_its_whole_subtree_idle(tree, n, ticks, seed):
    indexed = index_tree(tree)
    for interp, _, records, _ in _run(tree, n, ticks, seed):
        init = interp._init
        for rec in records:
            if rec.status is Status.RUNNING:
                continue
            i = indexed.ids.index(rec.node_id)
            lo, hi = i, indexed.end[i]
            assert interp.memory(rec.agent).slots[lo:hi] == init[lo:hi], rec


def test_plan_ranking_in_virtual_dict_states_leaves_the_real_state_alone():
    reg = LeafRegistry()

    def spend(amount):
        def act(s):
            s["energy"] -= amount
            s["log"].append(amount)
            return float(10 - amount)  # cheaper is better

        return act

    for amount in (1, 2, 3):
        reg.add("action", f"spend{amount}", spend(amount))
    reg.add("condition", "virtual", lambda s: s.is_virtual)
    only_virtual = Sequence((Condition("virtual"), Action("spend1")))
    tree = Plan((Action("spend3"), only_virtual, Action("spend2")))
    state = DictState(energy=10, log=[])
    assert Interpreter(tree, reg).tick(state) == (Status.SUCCEEDED, 8.0)
    # virtually the second child looked best (9) but fails for real; then spend2 (8) succeeds
    assert state == {"energy": 8, "log": [2]}


@settings(max_examples=12, deadline=None)
@given(
    best=st.integers(0, 3),
    gap=st.floats(1.0, 3.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_q_choice_converges_to_the_best_arm_of_a_bandit(best, gap, seed):
    means = np.zeros(4)
    means[best] = gap
    noise = np.random.default_rng(seed + 1)
    reg = LeafRegistry()
    reg.add("generator", "arms", lambda s: [0, 1, 2, 3])
    reg.add("key", "here", lambda s: 0)
    reg.add("action", "pull", lambda s, arm: float(means[arm] + noise.normal(0.0, 0.5)))
    tree = QChoice("arms", Action("pull"), "here", epsilon=0.1, alpha=0.1)
    tracer = ListTracer()
    interp = Interpreter(tree, reg, np.random.default_rng(seed), tracer)
    state = DictState()
    for _ in range(1500):
        interp.tick(state)
    q = interp.q_values("root")
    assert max(range(4), key=lambda arm: q.get((0, arm), 0.0)) == best
    assert abs(q[(0, best)] - gap) < 0.6
    recent = [r.reward for r in tracer.records[-400:] if r.node_id == "root"]
    assert np.mean(recent) > 0.8 * gap  # mostly exploiting the best arm
