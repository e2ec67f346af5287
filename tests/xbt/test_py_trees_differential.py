"""Differential test against py_trees 2.6: random trees, scripted leaves, tick by tick.

The node types both libraries share: sequence and choice with ``memory`` true or false
(``py_trees.composites.Sequence`` / ``Selector``), parallel ``all`` with ``synchronise`` true or
false (``SuccessOnAll``) and ``success_on_one`` (``SuccessOnOne``), negate (``Inverter``) and
suppress_failure (``FailureIsSuccess``), over scripted actions (SUCCEEDED/FAILED/RUNNING) and
conditions. Every tick both engines (the reference interpreter; the batched evaluator with two
identical agents) must give py_trees' root status, call the same leaves, and trace the same node
visits in the same order with the same statuses. py_trees visits are the behaviours its tick
generator yields (post-order, as the edlc trace); its halts are the ``stop(INVALID)`` calls on a
RUNNING child made by a memoryless sequence/selector (the top of the cascade), which edlc traces
as a halt record (status ``INACTIVE``). Halts made by parallels are not traced by edlc (see
``docs/xbt-semantics.md``) and are not compared here.

``EDLC_PYTREES_EXAMPLES`` sets the number of random trees (default 300).
"""

from __future__ import annotations

import itertools
import os
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from edlc.testing.scripted import ScriptWorld, leaf_roles, registry_for
from edlc.xbt.batched import BatchedEvaluator
from edlc.xbt.nodes import (
    Action,
    Choice,
    Condition,
    Negate,
    Node,
    Parallel,
    Sequence,
    Status,
    SuppressFailure,
)
from edlc.xbt.reference import Interpreter
from edlc.xbt.trace import ListTracer

py_trees = pytest.importorskip("py_trees")
PS = py_trees.common.Status

EXAMPLES = int(os.environ.get("EDLC_PYTREES_EXAMPLES", "300"))
TICKS = 8
S, F, R, H = Status.SUCCEEDED, Status.FAILED, Status.RUNNING, Status.INACTIVE
FROM_PT = {PS.SUCCESS: S, PS.FAILURE: F, PS.RUNNING: R}
TO_PT = {S: PS.SUCCESS, F: PS.FAILURE, R: PS.RUNNING}
INNER = ("sequence", "choice", "parallel", "negate", "suppress_failure")


@st.composite
def trees(draw: st.DrawFn, max_nodes: int = 14, max_depth: int = 4) -> Node:
    """A random tree of the shared node types; every leaf has its own name."""
    counter = itertools.count()
    budget = [max_nodes]

    def node(depth: int) -> Node:
        budget[0] -= 1
        if depth >= max_depth or budget[0] <= 0:
            kind = draw(st.sampled_from(["action", "action", "condition"]))
        elif depth == 0:
            kind = draw(st.sampled_from(INNER[:3]))
        else:
            kind = draw(st.sampled_from(["action", "condition", *INNER, *INNER[:3]]))
        if kind == "action":
            return Action(f"a{next(counter)}")
        if kind == "condition":
            return Condition(f"c{next(counter)}")
        if kind in ("negate", "suppress_failure"):
            child = node(depth + 1)
            return Negate(child) if kind == "negate" else SuppressFailure(child)
        kids = tuple(node(depth + 1) for _ in range(draw(st.sampled_from([0, 1, 2, 2, 3, 3]))))
        if kind == "sequence":
            return Sequence(kids, memory=draw(st.booleans()))
        if kind == "choice":
            return Choice(kids, memory=draw(st.booleans()))
        policy, sync = draw(
            st.sampled_from([("all", True), ("all", False), ("success_on_one", True)])
        )
        return Parallel(kids, policy, synchronise=sync)

    return node(0)


class Scripted(py_trees.behaviour.Behaviour):  # type: ignore[misc]
    """A py_trees leaf replaying the same script as the edlc leaf of that name."""

    def __init__(
        self, name: str, leaf: str, script: list[Any], calls: dict[str, int], condition: bool
    ):
        super().__init__(name=name)
        self.script, self.calls, self.leaf, self.condition = script, calls, leaf, condition

    def update(self) -> Any:
        n = self.calls[self.leaf]
        self.calls[self.leaf] = n + 1
        value = self.script[n]
        if self.condition:
            return PS.SUCCESS if value else PS.FAILURE
        return TO_PT[value[0]]


def to_py_trees(
    node: Node, node_id: str, scripts: dict[str, list[Any]], calls: dict[str, int]
) -> Any:
    """The py_trees mirror of an edlc tree; behaviour names are the edlc node ids."""
    kids = [to_py_trees(c, f"{node_id}/{i}", scripts, calls) for i, c in enumerate(node.children)]
    if isinstance(node, Action | Condition):
        return Scripted(node_id, node.leaf, scripts[node.leaf], calls, isinstance(node, Condition))
    if isinstance(node, Sequence):
        return py_trees.composites.Sequence(node_id, memory=node.memory, children=kids)
    if isinstance(node, Choice):
        return py_trees.composites.Selector(node_id, memory=node.memory, children=kids)
    if isinstance(node, Parallel):
        policy = (
            py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=node.synchronise)
            if node.policy == "all"
            else py_trees.common.ParallelPolicy.SuccessOnOne()
        )
        return py_trees.composites.Parallel(node_id, policy=policy, children=kids)
    if isinstance(node, Negate):
        return py_trees.decorators.Inverter(node_id, child=kids[0])
    assert isinstance(node, SuppressFailure)
    return py_trees.decorators.FailureIsSuccess(node_id, child=kids[0])


def watch_halts(root: Any, trace: list[tuple[str, Status]]) -> None:
    """Record, in ``trace``, each halt of a RUNNING child by a memoryless sequence/selector.

    Call once per tree (the wrappers append to this ``trace`` list; clear it between ticks).
    """
    memoryless = (py_trees.composites.Sequence, py_trees.composites.Selector)
    stopping: list[Any] = []

    for behaviour in root.iterate():
        original = behaviour.stop

        def stop(new_status: Any, b: Any = behaviour, original: Any = original) -> None:
            top = not stopping
            halted = new_status == PS.INVALID and b.status == PS.RUNNING
            stopping.append(b)
            try:
                original(new_status)
            finally:
                stopping.pop()
            parent = b.parent
            if top and halted and isinstance(parent, memoryless) and not parent.memory:
                trace.append((b.name, H))

        behaviour.stop = stop


def py_trees_run(
    tree: Node, scripts: dict[str, list[Any]]
) -> tuple[list[list[tuple[str, Status]]], list[dict[str, int]]]:
    """py_trees' trace and cumulative leaf calls per tick."""
    calls = dict.fromkeys(scripts, 0)
    root = to_py_trees(tree, "root", scripts, calls)
    traces, counts = [], []
    trace: list[tuple[str, Status]] = []
    watch_halts(root, trace)
    for _ in range(TICKS):
        for visited in root.tick():
            trace.append((visited.name, FROM_PT[visited.status]))
        traces.append(list(trace))
        trace.clear()
        counts.append(dict(calls))
    return traces, counts


@st.composite
def cases(draw: st.DrawFn) -> tuple[Node, dict[str, list[Any]]]:
    """A tree and, per leaf, a script long enough for every tick."""
    tree = draw(trees())
    scripts: dict[str, list[Any]] = {}
    for name, role in leaf_roles(tree).items():
        if role == "condition":
            scripts[name] = draw(st.lists(st.booleans(), min_size=TICKS, max_size=TICKS))
        else:
            entry = st.tuples(st.sampled_from([S, S, F, R, R]), st.sampled_from([0.0, 1.0]))
            scripts[name] = draw(st.lists(entry, min_size=TICKS, max_size=TICKS))
    return tree, scripts


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(cases())
def test_random_trees_agree_with_py_trees_tick_by_tick(case: tuple[Node, dict[str, list[Any]]]):
    tree, scripts = case
    expected, expected_calls = py_trees_run(tree, scripts)
    registry = registry_for(leaf_roles(tree))
    n = 2
    w_ref, w_bat = ScriptWorld.from_lists(scripts, 1), ScriptWorld.from_lists(scripts, n)
    t_ref, t_bat = ListTracer(), ListTracer()
    ref = Interpreter(tree, registry, tracer=t_ref)
    bat = BatchedEvaluator(tree, registry, n, tracer=t_bat)
    for tick in range(TICKS):
        status, _ = ref.tick(w_ref.agent(0))
        bs, _ = bat.tick(w_bat)
        want = expected[tick]
        assert status is want[-1][1], f"root status, tick {tick}"
        assert bs.tolist() == [int(status)] * n, f"batched root status, tick {tick}"
        got = [(r.node_id, r.status) for r in t_ref.records]
        assert got == want, f"reference trace, tick {tick}"
        for agent in range(n):
            mine = [(r.node_id, r.status) for r in t_bat.by_agent() if r.agent == agent]
            assert mine == want, f"batched trace of agent {agent}, tick {tick}"
        calls = {name: int(w_ref.calls[name][0]) for name in scripts}
        assert calls == expected_calls[tick], f"leaf calls, tick {tick}"
        t_ref.clear()
        t_bat.clear()


def test_the_mirror_is_faithful_on_a_known_case():
    """A hand-checked reactive selector case, so the harness itself can fail."""
    tree = Choice((Condition("c0"), Action("a1")), memory=False)
    scripts: dict[str, list[Any]] = {"c0": [False, True] + [False] * 6, "a1": [(R, 0.0)] * 8}
    traces, calls = py_trees_run(tree, scripts)
    assert traces[0] == [("root/0", F), ("root/1", R), ("root", R)]
    assert traces[1] == [("root/0", S), ("root/1", H), ("root", S)]
    assert calls[1] == {"c0": 2, "a1": 1}
