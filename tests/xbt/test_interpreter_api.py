"""The reference interpreter's API: construction errors, agents, memory, reset, tracing, states."""

from __future__ import annotations

import numpy as np
import pytest

from edlc.errors import EdlcError
from edlc.testing.scripted import ScriptWorld, leaf_roles, registry_for
from edlc.xbt import (
    Action,
    Choice,
    Condition,
    DictState,
    ExternalChoice,
    Interpreter,
    LeafRegistry,
    ListTracer,
    QChoice,
    Repeat,
    Result,
    Sequence,
    State,
    Status,
    Timeout,
    TraceRecord,
    UnknownLeafError,
    When,
    XbtError,
)

S, F, R = Status.SUCCEEDED, Status.FAILED, Status.RUNNING


def _registry() -> LeafRegistry:
    reg = LeafRegistry()
    reg.add("condition", "ready", lambda s: s["ready"])
    reg.add("action", "work", lambda s: Result(R, 1.0) if s["busy"] else 2.0)
    return reg


def test_unknown_leaf_fails_fast_naming_the_node():
    tree = Sequence((Condition("ready"), Choice((Action("work"), Action("nope")))))
    with pytest.raises(UnknownLeafError, match=r"node root/1/1: unknown action 'nope'"):
        Interpreter(tree, _registry())


def test_unknown_guard_generator_and_key_are_reported():
    reg = _registry()
    with pytest.raises(UnknownLeafError, match="root: unknown condition 'g'"):
        Interpreter(When("g", Action("work")), reg)
    with pytest.raises(UnknownLeafError, match="unknown generator"):
        Interpreter(ExternalChoice("gen", Action("work")), reg)
    reg.add("generator", "gen", lambda s: [])
    with pytest.raises(UnknownLeafError, match="unknown key"):
        Interpreter(QChoice("gen", Action("work"), "key", epsilon=0.0), reg)


def test_leaf_with_only_a_batched_form_is_rejected_by_the_reference():
    reg = LeafRegistry()
    reg.add("action", "fast", batched=lambda ctx, agents: None)
    with pytest.raises(UnknownLeafError, match="no reference"):
        Interpreter(Action("fast"), reg)


def test_errors_are_edlc_errors_with_one_line_messages():
    with pytest.raises(EdlcError):
        Interpreter(Repeat(Action("work"), 0), _registry())
    with pytest.raises(XbtError, match="timeout ticks must be >= 1"):
        Interpreter(Timeout(Action("work"), 0), _registry())
    with pytest.raises(XbtError, match="duplicate node id"):
        Interpreter(Sequence((Action("work", name="x"), Action("work", name="x"))), _registry())
    with pytest.raises(XbtError, match="must be an action or condition"):
        Interpreter(ExternalChoice("gen", Sequence(())), _registry())


def test_exploring_q_choice_requires_a_generator():
    reg = _registry()
    reg.add("generator", "gen", lambda s: [])
    reg.add("key", "key", lambda s: 0)
    with pytest.raises(XbtError, match="pass rng"):
        Interpreter(QChoice("gen", Action("work"), "key", epsilon=0.1), reg)
    Interpreter(QChoice("gen", Action("work"), "key", epsilon=0.0), reg)  # greedy: no rng needed


@pytest.mark.parametrize("bad", [True, "x", None, Status.INACTIVE, Result(Status.INACTIVE, 0.0)])
def test_invalid_action_results_are_errors(bad):
    reg = LeafRegistry()
    reg.add("action", "bad", lambda s: bad)
    with pytest.raises(XbtError, match="node root"):
        Interpreter(Action("bad"), reg).tick(DictState())


@pytest.mark.parametrize(
    ("value", "expected"),
    [(2, (S, 2.0)), (np.float64(1.5), (S, 1.5)), (F, (F, 0.0)), ((R, 3), (R, 3.0))],
)
def test_action_return_forms(value, expected):
    reg = LeafRegistry()
    reg.add("action", "a", lambda s: value)
    assert Interpreter(Action("a"), reg).tick(DictState()) == expected


def test_each_agent_has_its_own_memory_and_reset_forgets_it():
    tree = Sequence((Action("a"), Action("b")))
    roles = leaf_roles(tree)
    world = ScriptWorld.from_lists({"a": [1.0] * 3, "b": [(R, 1.0), 2.0, 2.0]}, n_agents=2)
    interp = Interpreter(tree, registry_for(roles))
    assert interp.tick(world.agent(0), agent=0) == (R, 2.0)
    assert interp.state_of(0) == {"root": 1}  # resume at child 1
    assert interp.state_of(1) == {}
    assert interp.tick(world.agent(1), agent=1) == (R, 2.0)
    assert interp.tick(world.agent(0), agent=0) == (S, 2.0)  # agent 0 resumed at b
    assert interp.agents == [0, 1]
    interp.reset(1)
    assert interp.state_of(1) == {}
    assert interp.tick(world.agent(1), agent=1) == (S, 3.0)  # agent 1 restarted at a
    assert world.calls["a"].tolist() == [1, 2]


def test_reset_keeps_q_tables_unless_learning():
    reg = LeafRegistry()
    reg.add("generator", "gen", lambda s: [0])
    reg.add("key", "key", lambda s: 0)
    reg.add("action", "go", lambda s, c: 4.0)
    interp = Interpreter(QChoice("gen", Action("go"), "key", epsilon=0.0, alpha=0.5), reg)
    interp.tick(DictState())
    assert interp.q_values("root") == {(0, 0): 2.0}
    interp.reset()
    assert interp.q_values("root") == {(0, 0): 2.0}
    interp.reset(learning=True)
    assert interp.q_values("root") == {}
    with pytest.raises(XbtError, match="not a q_choice"):
        interp.q_values("root/0")
    with pytest.raises(XbtError, match="no node"):
        interp.q_values("root/9")


def test_tick_many_checks_its_arguments():
    interp = Interpreter(Action("work"), _registry())
    states = [DictState(busy=False), DictState(busy=True)]
    assert interp.tick_many(states, [3, 7]) == [(S, 2.0), (R, 1.0)]
    with pytest.raises(XbtError, match="ascending"):
        interp.tick_many(states, [7, 3])
    with pytest.raises(XbtError, match="2 states for 1 agents"):
        interp.tick_many(states, [1])


def test_tracer_gets_every_visit_in_post_order():
    tree = Sequence((Condition("ready"), Action("work")), name="top")
    tracer = ListTracer()
    interp = Interpreter(tree, _registry(), tracer=tracer)
    interp.tick(DictState(ready=True, busy=False), agent=5)
    assert tracer.records == [
        TraceRecord(5, "top/0", S, 0.0),
        TraceRecord(5, "top/1", S, 2.0),
        TraceRecord(5, "top", S, 2.0),
    ]
    assert len(tracer) == 3
    tracer.clear()
    assert tracer.records == []


def test_trace_by_agent_is_a_stable_sort():
    tracer = ListTracer()
    for agent, node in [(1, "a"), (0, "b"), (1, "c"), (0, "d")]:
        tracer.record(agent, node, S, 0.0)
    assert [r.node_id for r in tracer.by_agent()] == ["b", "d", "a", "c"]


def test_dict_state_virtual_is_a_deep_copy():
    s = DictState({"pos": [0, 0]}, battery=3)
    v = s.virtual()
    v["pos"][0] = 5
    v["battery"] = 1
    del v["pos"]
    assert s == {"pos": [0, 0], "battery": 3}
    assert v.is_virtual and not s.is_virtual
    assert isinstance(s, State) and len(s) == 2 and sorted(s) == ["battery", "pos"]
    assert "is_virtual=True" in repr(v)


def test_node_ids_are_pre_order_paths():
    tree = Sequence((Action("work"), When("ready", Action("work", name="w"))), name="r")
    assert Interpreter(tree, _registry()).node_ids == ("r", "r/0", "r/1", "r/1/w")
