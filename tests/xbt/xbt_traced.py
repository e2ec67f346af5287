"""Both engines, traced, tick by tick: the helper of the reactive and BT.CPP tick tables."""

from __future__ import annotations

from typing import Any

from edlc.testing.scripted import ScriptWorld, leaf_roles, registry_for
from edlc.xbt.batched import BatchedEvaluator
from edlc.xbt.nodes import Node, Status
from edlc.xbt.reference import Interpreter
from edlc.xbt.trace import ListTracer

H = Status.INACTIVE  # the status of a halt record


def run_traced(
    tree: Node, scripts: dict[str, list[Any]], ticks: int, n_batched: int = 3
) -> tuple[list[tuple[Status, float]], list[list[tuple[str, Status]]], ScriptWorld]:
    """Both engines, traced: per tick the root result and the (node id, status) records."""
    registry = registry_for(leaf_roles(tree))
    w_ref = ScriptWorld.from_lists(scripts, 1)
    w_bat = ScriptWorld.from_lists(scripts, n_batched)
    t_ref, t_bat = ListTracer(), ListTracer()
    ref = Interpreter(tree, registry, tracer=t_ref)
    bat = BatchedEvaluator(tree, registry, n_batched, tracer=t_bat)
    out, traces = [], []
    for tick in range(ticks):
        status, reward = ref.tick(w_ref.agent(0))
        bs, br = bat.tick(w_bat)
        assert bs.tolist() == [int(status)] * n_batched, f"batched status, tick {tick}"
        assert br.tolist() == [reward] * n_batched, f"batched reward, tick {tick}"
        trace = [(r.node_id, r.status) for r in t_ref.records]
        for agent in range(n_batched):
            mine = [(r.node_id, r.status) for r in t_bat.by_agent() if r.agent == agent]
            assert mine == trace, f"batched trace of agent {agent}, tick {tick}"
        assert all(r.reward == 0.0 for r in t_ref.records if r.status is H)
        out.append((status, reward))
        traces.append(trace)
        t_ref.clear()
        t_bat.clear()
    return out, traces, w_ref
