"""Memoryless (reactive) sequences and choices, and the parallel policies, tick by tick.

py_trees style: scripted children, the expected (status, reward) and the expected trace (every
node visit and every halt record) at every tick, on the reference interpreter and on the batched
evaluator (three identical agents). Scripts do not cycle: a leaf ticked more often than scripted
fails the test, so the tables also pin down which children are (not) re-ticked.
"""

from __future__ import annotations

import numpy as np
from xbt_traced import run_traced

from edlc.testing.scripted import ScriptWorld, leaf_roles, registry_for
from edlc.xbt.batched import BatchedEvaluator
from edlc.xbt.nodes import Action, Choice, Condition, Parallel, Sequence, Status
from edlc.xbt.reference import Interpreter

S, F, R, H = Status.SUCCEEDED, Status.FAILED, Status.RUNNING, Status.INACTIVE  # H: a halt record


def test_reactive_sequence_rechecks_the_guard_and_halts_the_running_action():
    tree = Sequence((Condition("ok"), Action("move")), memory=False)
    scripts = {"ok": [True, True, False, True], "move": [(R, 1.0), (R, 1.0), (S, 2.0)]}
    out, traces, world = run_traced(tree, scripts, ticks=4)
    assert out == [(R, 1.0), (R, 1.0), (F, 0.0), (S, 2.0)]
    assert traces[1] == [("root/0", S), ("root/1", R), ("root", R)]
    assert traces[2] == [("root/0", F), ("root/1", H), ("root", F)]  # move halted
    assert traces[3] == [("root/0", S), ("root/1", S), ("root", S)]
    assert world.calls["ok"].tolist() == [4]  # the guard: every tick


def test_memory_sequence_skips_the_guard_while_the_action_runs():
    tree = Sequence((Condition("ok"), Action("move")))  # memory=True: today's behaviour
    out, traces, world = run_traced(tree, {"ok": [True], "move": [(R, 1.0), (R, 1.0), 2.0]}, 3)
    assert out == [(R, 1.0), (R, 1.0), (S, 2.0)]
    assert traces[1] == [("root/1", R), ("root", R)]
    assert world.calls["ok"].tolist() == [1]


def test_reactive_sequence_halts_a_later_child_when_an_earlier_one_runs():
    tree = Sequence((Action("x"), Action("a")), memory=False)
    scripts = {"x": [1.0, (R, 0.5), 2.0], "a": [(R, 3.0), 4.0]}
    out, traces, _ = run_traced(tree, scripts, ticks=3)
    # t1: x S, a R; t2: x R (a not reached: halted); t3: x S, a from scratch S
    assert out == [(R, 4.0), (R, 0.5), (S, 6.0)]
    assert traces[1] == [("root/0", R), ("root/1", H), ("root", R)]
    assert traces[2] == [("root/0", S), ("root/1", S), ("root", S)]


def test_reactive_sequence_does_not_halt_the_child_it_reaches():
    tree = Sequence((Condition("c"), Action("a"), Action("b")), memory=False)
    scripts = {"c": [True] * 3, "a": [1.0, 1.0, 1.0], "b": [(R, 0.0), (R, 0.0), (F, 0.0)]}
    out, traces, _ = run_traced(tree, scripts, ticks=3)
    assert out == [(R, 1.0), (R, 1.0), (F, 1.0)]
    assert all(status is not H for trace in traces for _, status in trace)


def test_halting_resets_the_whole_subtree():
    inner = Sequence((Action("a"), Action("b")))  # with memory: resumes at b...
    tree = Sequence((Condition("c"), inner), memory=False)
    scripts = {"c": [True, False, True, True], "a": [1.0, 1.0], "b": [(R, 0.0), 2.0]}
    out, traces, world = run_traced(tree, scripts, ticks=3)
    # t1: a S, b R; t2: c F, inner halted; t3: inner restarts at a (not b); b S
    assert out == [(R, 1.0), (F, 0.0), (S, 3.0)]
    assert traces[1] == [("root/0", F), ("root/1", H), ("root", F)]  # one record: the subtree
    assert traces[2][:2] == [("root/0", S), ("root/1/0", S)]
    assert world.calls["a"].tolist() == [2]


def test_reactive_choice_higher_priority_preempts_and_halts_the_lower_one():
    high = Sequence((Condition("see"), Action("chase")), name="high")
    tree = Choice((high, Action("wander")), memory=False, name="top")
    scripts = {
        "see": [False, False, True, True],
        "chase": [(R, 1.0), 5.0],
        "wander": [(R, 0.5), (R, 0.5)],
    }
    out, traces, _ = run_traced(tree, scripts, ticks=4)
    assert out == [(R, 0.5), (R, 0.5), (R, 1.0), (S, 5.0)]
    assert traces[1] == [("top/high/0", F), ("top/high", F), ("top/1", R), ("top", R)]
    assert traces[2] == [
        ("top/high/0", S),
        ("top/high/1", R),
        ("top/high", R),
        ("top/1", H),  # wander halted after high's visit, before the choice's own
        ("top", R),
    ]
    # high (a sequence with memory) resumes at chase without re-checking see
    assert traces[3] == [("top/high/1", S), ("top/high", S), ("top", S)]


def test_memory_choice_keeps_the_lower_priority_running():
    high = Sequence((Condition("see"), Action("chase")))
    tree = Choice((high, Action("wander")))
    scripts = {"see": [False], "chase": [], "wander": [(R, 0.5), (R, 0.5), 1.0]}
    out, _, world = run_traced(tree, scripts, ticks=3)
    assert out == [(R, 0.5), (R, 0.5), (S, 1.0)]
    assert world.calls["see"].tolist() == [1]  # never re-checked while wander runs


def test_reactive_choice_halts_when_a_higher_child_succeeds():
    tree = Choice((Condition("done"), Action("work")), memory=False)
    scripts = {"done": [False, False, True, False], "work": [(R, 1.0), (R, 1.0), (R, 1.5)]}
    out, traces, _ = run_traced(tree, scripts, ticks=4)
    assert out == [(R, 1.0), (R, 1.0), (S, 0.0), (R, 1.5)]
    assert traces[2] == [("root/0", S), ("root/1", H), ("root", S)]
    assert traces[3] == [("root/0", F), ("root/1", R), ("root", R)]  # work starts afresh


def test_reactive_choice_running_child_failing_falls_through():
    tree = Choice((Condition("c"), Action("a"), Action("b")), memory=False)
    scripts = {"c": [False, False], "a": [(R, 1.0), (F, 1.0)], "b": [3.0]}
    out, traces, _ = run_traced(tree, scripts, ticks=2)
    assert out == [(R, 1.0), (S, 4.0)]
    assert [s for _, s in traces[1]] == [F, F, S, S]


def test_parallel_success_on_one_succeeds_at_the_first_success_and_halts_the_rest():
    tree = Parallel((Action("a"), Action("b")), "success_on_one")
    scripts = {"a": [(R, 1.0), 1.0, (R, 0.0)], "b": [(R, 2.0), (R, 2.0), (R, 0.0)]}
    out, traces, world = run_traced(tree, scripts, ticks=3)
    assert out == [(R, 3.0), (S, 3.0), (R, 0.0)]
    assert traces[1] == [("root/0", S), ("root/1", R), ("root", S)]  # b halted (untraced)
    assert world.calls["b"].tolist() == [3]


def test_parallel_success_on_one_failure_wins_over_success():
    tree = Parallel((Action("a"), Action("b"), Action("c")), "success_on_one")
    scripts = {"a": [1.0], "b": [(F, 0.5)], "c": [(R, 0.0)]}
    out, _, _ = run_traced(tree, scripts, ticks=1)
    assert out == [(F, 1.5)]


def test_parallel_all_unsynchronised_reticks_children_that_succeeded():
    tree = Parallel((Action("a"), Action("b")), "all", synchronise=False)
    scripts = {"a": [1.0, 1.0, 1.0], "b": [(R, 0.0), 2.0, (F, 0.0)]}
    out, traces, world = run_traced(tree, scripts, ticks=3)
    # t1: a S, b R; t2: a S again (re-ticked), b S; t3: a S, b F
    assert out == [(R, 1.0), (S, 3.0), (F, 1.0)]
    assert traces[1] == [("root/0", S), ("root/1", S), ("root", S)]
    assert world.calls["a"].tolist() == [3]


def test_parallel_all_unsynchronised_needs_all_in_the_same_tick():
    tree = Parallel((Action("a"), Action("b")), "all", synchronise=False)
    scripts = {"a": [1.0, (R, 0.0), 1.0], "b": [(R, 0.0), 1.0, 1.0]}
    out, _, _ = run_traced(tree, scripts, ticks=3)
    assert out == [(R, 1.0), (R, 1.0), (S, 2.0)]


def test_parallel_all_synchronised_skips_children_that_succeeded():
    tree = Parallel((Action("a"), Action("b")), "all")
    scripts = {"a": [1.0], "b": [(R, 0.0), 2.0]}
    out, _, world = run_traced(tree, scripts, ticks=2)
    assert out == [(R, 1.0), (S, 2.0)]
    assert world.calls["a"].tolist() == [1]


def test_parallel_any_ignores_failed_children_until_all_fail():
    tree = Parallel((Action("a"), Action("b")), "any")
    scripts = {"a": [(F, 1.0)], "b": [(R, 0.0), (R, 0.0), (F, 0.0)]}
    out, _, world = run_traced(tree, scripts, ticks=3)
    assert out == [(R, 1.0), (R, 0.0), (F, 0.0)]
    assert world.calls["a"].tolist() == [1]


def test_empty_new_composites():
    for tree, status in [
        (Sequence((), memory=False), S),
        (Choice((), memory=False), F),
        (Parallel((), "success_on_one"), S),
        (Parallel((), "all", synchronise=False), S),
    ]:
        out, traces, _ = run_traced(tree, {}, ticks=2)
        assert out == [(status, 0.0)] * 2, tree
        assert traces == [[("root", status)]] * 2


def test_untraced_engines_agree_and_halts_still_reset_memory():
    tree = Sequence((Condition("ok"), Sequence((Action("a"), Action("b")))), memory=False)
    scripts = {"ok": [True, False, True], "a": [1.0, 1.0], "b": [(R, 0.0), 2.0]}
    registry = registry_for(leaf_roles(tree))
    ref = Interpreter(tree, registry)
    bat = BatchedEvaluator(tree, registry, 2)
    w_ref = ScriptWorld.from_lists(scripts, 1)
    w_bat = ScriptWorld.from_lists(scripts, 2)
    got = []
    for _ in range(3):
        status, reward = ref.tick(w_ref.agent(0))
        bs, br = bat.tick(w_bat)
        assert np.array_equal(bs, [int(status)] * 2) and np.array_equal(br, [reward] * 2)
        got.append((status, reward))
    assert got == [(R, 1.0), (F, 0.0), (S, 3.0)]
    assert ref.state_of(0) == {}
