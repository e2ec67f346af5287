"""Decorators, py_trees style: scripted child, expected (status, reward) at every tick.

Run on both engines (see :func:`edlc.testing.scripted.run_both`); scripts do not cycle.
"""

from __future__ import annotations

from edlc.testing.scripted import run_both
from edlc.xbt.nodes import (
    Action,
    Negate,
    Repeat,
    Retry,
    Sequence,
    Status,
    SuppressFailure,
    Timeout,
    Until,
    When,
)

S, F, R = Status.SUCCEEDED, Status.FAILED, Status.RUNNING


def test_negate_swaps_success_and_failure_keeps_reward():
    out, _ = run_both(Negate(Action("a")), {"a": [1.0, (F, 2.0), (R, 3.0)]}, ticks=3)
    assert out == [(F, 1.0), (S, 2.0), (R, 3.0)]


def test_suppress_failure():
    out, _ = run_both(SuppressFailure(Action("a")), {"a": [1.0, (F, 2.0), (R, 3.0)]}, ticks=3)
    assert out == [(S, 1.0), (S, 2.0), (R, 3.0)]


def test_when_guards_every_tick_and_halts_the_running_child():
    tree = When("g", Sequence((Action("a"), Action("b"))))
    out, world = run_both(
        tree, {"g": [True, False, True], "a": [1.0, 1.0], "b": [(R, 2.0), 3.0]}, ticks=3
    )
    # t2 the guard fails while the sequence runs: FAILED, halted; t3 it restarts at a
    assert out == [(R, 3.0), (F, 0.0), (S, 4.0)]
    assert world.calls["a"].tolist() == [2]


def test_when_passes_child_status_through():
    out, _ = run_both(When("g", Action("a")), {"g": [True, True], "a": [(F, 1.0), 2.0]}, ticks=2)
    assert out == [(F, 1.0), (S, 2.0)]


def test_until_restarts_the_child_after_success_until_the_condition_holds():
    tree = Until("g", Action("a"))
    out, world = run_both(tree, {"a": [1.0, (R, 2.0), 3.0, (F, 4.0)], "g": [False, True]}, ticks=4)
    # the condition is checked only after a success
    assert out == [(R, 1.0), (R, 2.0), (S, 3.0), (F, 4.0)]
    assert world.calls["g"].tolist() == [2]


def test_repeat_counts_successes_and_resets_after_finishing():
    tree = Repeat(Action("a"), 2)
    out, _ = run_both(tree, {"a": [1.0, (R, 2.0), 3.0, 4.0, (F, 5.0), 6.0, 7.0]}, ticks=7)
    # t1 1st success; t3 2nd -> S and reset; t4 1st again; t5 failure -> F and reset; t6, t7
    assert out == [(R, 1.0), (R, 2.0), (S, 3.0), (R, 4.0), (F, 5.0), (R, 6.0), (S, 7.0)]


def test_repeat_once_is_transparent():
    out, _ = run_both(Repeat(Action("a"), 1), {"a": [1.0, (R, 2.0), (F, 3.0)]}, ticks=3)
    assert out == [(S, 1.0), (R, 2.0), (F, 3.0)]


def test_retry_counts_failures_and_resets_after_finishing():
    tree = Retry(Action("a"), 2)
    out, _ = run_both(tree, {"a": [(F, 1.0), (R, 2.0), (F, 3.0), (F, 4.0), 5.0, (F, 6.0)]}, ticks=6)
    # t3 2nd failure -> F and reset; t4 1st failure; t5 success -> S and reset; t6 1st failure
    assert out == [(R, 1.0), (R, 2.0), (F, 3.0), (R, 4.0), (S, 5.0), (R, 6.0)]


def test_timeout_fails_when_the_child_runs_too_long_and_restarts_it():
    tree = Timeout(Action("a"), 2)
    out, _ = run_both(tree, {"a": [(R, 1.0), (R, 2.0), (R, 3.0), 4.0, (R, 5.0), 6.0]}, ticks=6)
    assert out == [(R, 1.0), (F, 2.0), (R, 3.0), (S, 4.0), (R, 5.0), (S, 6.0)]


def test_timeout_halts_the_whole_subtree():
    tree = Timeout(Sequence((Action("a"), Action("b"))), 2)
    out, world = run_both(tree, {"a": [1.0, 1.0], "b": [(R, 1.0), (R, 1.0), 2.0]}, ticks=3)
    # t2 fires: the sequence running at b is halted; t3 restarts at a
    assert out == [(R, 2.0), (F, 1.0), (S, 3.0)]
    assert world.calls["a"].tolist() == [2]


def test_timeout_of_one_tick():
    out, _ = run_both(Timeout(Action("a"), 1), {"a": [(R, 1.0), 2.0]}, ticks=2)
    assert out == [(F, 1.0), (S, 2.0)]


def test_nested_decorators_and_memory_of_distinct_nodes():
    tree = Sequence((Repeat(Action("a"), 2), Negate(Retry(Action("b"), 2))))
    out, _ = run_both(tree, {"a": [1.0, 1.0, 1.0, 1.0], "b": [(F, 0.5), (F, 0.5), 1.0]}, ticks=4)
    # t1 repeat R; t2 repeat S, retry R (1st failure); t3 retry F -> negate S -> S; t4 repeat R
    assert out == [(R, 1.0), (R, 1.5), (S, 0.5), (R, 1.0)]
