"""Differential tests: the batched evaluator gives exactly the reference results, tick by tick.

Random trees of every node type over scripted leaves (per-agent scripts, with RUNNING frequent),
random swarm sizes and agent subsets, several ticks: identical statuses, rewards, traces, leaf
call counts and Q-tables. Some leaves only have a reference form (the per-agent fallback).
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from xbt_engine_trees import engine_trees

from edlc.testing.scripted import ScriptWorld, leaf_roles, registry_for
from edlc.xbt.batched import BatchedEvaluator
from edlc.xbt.engines import ReferenceSwarm, make_evaluator
from edlc.xbt.nodes import QChoice
from edlc.xbt.trace import ListTracer


def _subset(data: st.DataObject, n: int) -> np.ndarray | None:
    if data.draw(st.integers(0, 2)):
        return None
    picked = data.draw(st.lists(st.integers(0, n - 1), unique=True, max_size=n))
    return np.array(sorted(picked), np.int64)


def _compare_q(ref: ReferenceSwarm, bat: BatchedEvaluator, n: int) -> None:
    interp = ref.interpreter
    for i, node in enumerate(interp.indexed.nodes):
        if not isinstance(node, QChoice):
            continue
        node_id = interp.indexed.ids[i]
        values = bat.q_table(node_id).values
        expected = np.full_like(values, node.initial)
        for a in range(n):
            for (key, cand), q in interp.q_values(node_id, a).items():
                expected[a, key, cand] = q
        np.testing.assert_array_equal(values, expected, err_msg=node_id)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    tree=engine_trees(),
    n=st.integers(1, 40),
    ticks=st.integers(1, 8),
    seed=st.integers(0, 2**32 - 1),
    data=st.data(),
)
def test_batched_equals_reference(tree, n, ticks, seed, data):
    roles = leaf_roles(tree)
    batched = data.draw(st.sets(st.sampled_from(sorted(roles)))) if roles else set()
    registry = registry_for(roles, batched)
    w_ref, w_bat = ScriptWorld.random(roles, n, seed), ScriptWorld.random(roles, n, seed)
    t_ref, t_bat = ListTracer(), ListTracer()
    ref = ReferenceSwarm(tree, registry, n, np.random.default_rng(seed), tracer=t_ref)
    bat = BatchedEvaluator(tree, registry, n, np.random.default_rng(seed), tracer=t_bat)
    for tick in range(ticks):
        agents = _subset(data, n)
        rs, rr = ref.tick(w_ref, agents)
        bs, br = bat.tick(w_bat, agents)
        np.testing.assert_array_equal(bs, rs, err_msg=f"status, tick {tick}")
        np.testing.assert_array_equal(br, rr, err_msg=f"reward, tick {tick}")
        assert t_bat.by_agent() == t_ref.by_agent(), f"trace, tick {tick}"
        t_ref.clear()
        t_bat.clear()
    for name in roles:
        np.testing.assert_array_equal(w_bat.calls[name], w_ref.calls[name], err_msg=name)
    _compare_q(ref, bat, n)


@settings(max_examples=40, deadline=None)
@given(tree=engine_trees(max_nodes=10), n=st.integers(1, 12), seed=st.integers(0, 2**16))
def test_auto_ticker_paths_agree(tree, n, seed):
    roles = leaf_roles(tree)
    registry = registry_for(roles)
    out = []
    for mode in ("reference", "batched"):
        world = ScriptWorld.random(roles, n, seed)
        ticker = make_evaluator(tree, registry, n, np.random.default_rng(seed), mode=mode)
        assert ticker.mode == mode
        out.append([tuple(a.copy() for a in ticker.tick(world)) for _ in range(4)])
    for (s1, r1), (s2, r2) in zip(*out, strict=True):
        np.testing.assert_array_equal(s1, s2)
        np.testing.assert_array_equal(r1, r2)
