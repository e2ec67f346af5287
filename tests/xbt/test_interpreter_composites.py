"""Composites, py_trees style: scripted children, the expected (status, reward) at every tick.

Each table runs on the reference interpreter and (with identical agents) on the batched evaluator
(:func:`edlc.testing.scripted.run_both`). Scripts do not cycle: a leaf ticked more often than
scripted fails the test, so the tables also pin down which children are (not) re-ticked.
"""

from __future__ import annotations

import pytest

from edlc.testing.scripted import run_both
from edlc.xbt.nodes import (
    Action,
    Choice,
    Condition,
    ExternalChoice,
    Parallel,
    Plan,
    QChoice,
    Sequence,
    Status,
)

S, F, R = Status.SUCCEEDED, Status.FAILED, Status.RUNNING


def test_sequence_resumes_running_child_and_resets_after_finishing():
    tree = Sequence((Action("a"), Action("b")))
    out, world = run_both(
        tree,
        {"a": [1.0, 1.0, (F, 0.5)], "b": [(R, 2.0), 3.0, (F, 4.0)]},
        ticks=4,
    )
    # t1 a S, b R; t2 only b (resumed) S; t3 restart: a S, b F; t4 restart: a F
    assert out == [(R, 3.0), (S, 3.0), (F, 5.0), (F, 0.5)]
    assert world.calls["a"].tolist() == [3]


def test_sequence_of_conditions_and_empty_sequence():
    tree = Sequence((Condition("c"), Sequence(()), Action("a")))
    out, _ = run_both(tree, {"c": [True, False], "a": [2.5]}, ticks=2)
    assert out == [(S, 2.5), (F, 0.0)]


def test_choice_resumes_running_child_then_tries_the_rest_from_scratch():
    tree = Choice((Action("a"), Action("b")))
    out, _ = run_both(
        tree,
        {"a": [(F, 1.0), (F, 1.0), (S, 2.0)], "b": [(R, 1.0), 5.0, (F, -1.0)]},
        ticks=4,
    )
    # t1 a F, b R; t2 b resumed S; t3 a F, b F; t4 a S (b not ticked)
    assert out == [(R, 2.0), (S, 5.0), (F, 0.0), (S, 2.0)]


def test_choice_resumed_child_failing_continues_with_later_children():
    tree = Choice((Action("a"), Action("b"), Action("c")))
    out, _ = run_both(tree, {"a": [(F, 0.0)], "b": [(R, 1.0), (F, 1.0)], "c": [4.0]}, ticks=2)
    assert out == [(R, 1.0), (S, 5.0)]


def test_empty_composites():
    for tree, status in [
        (Sequence(()), S),
        (Choice(()), F),
        (Parallel((), "all"), S),
        (Parallel((), "any"), F),
        (Plan(()), F),
    ]:
        out, _ = run_both(tree, {}, ticks=2)
        assert out == [(status, 0.0)] * 2, tree


def test_parallel_all_ticks_unfinished_children_until_all_succeed():
    tree = Parallel((Action("a"), Action("b")), "all")
    out, _ = run_both(
        tree,
        {"a": [(R, 1.0), 1.0, (F, 0.5)], "b": [(R, 2.0), (R, 2.0), 2.0, (R, 1.0)]},
        ticks=4,
    )
    # t3: a already succeeded, not ticked; t4: a fails -> FAILED (b was ticked too, then halted)
    assert out == [(R, 3.0), (R, 3.0), (S, 2.0), (F, 1.5)]


def test_parallel_halts_a_running_child_when_decided():
    tree = Parallel((Action("a"), Sequence((Action("c"), Action("d")))), "all")
    out, _ = run_both(
        tree,
        {"a": [(R, 0.0), (F, 0.0), 0.0], "c": [10.0, 10.0], "d": [(R, 1.0), (R, 1.0), 2.0]},
        ticks=3,
    )
    # t2 a fails: FAILED and the sequence (running at d) halted; t3 it restarts at c
    assert out == [(R, 11.0), (F, 1.0), (S, 12.0)]


def test_parallel_any_succeeds_at_first_success_fails_when_all_failed():
    tree = Parallel((Action("a"), Action("b")), "any")
    out, _ = run_both(tree, {"a": [(R, 1.0), 1.0, (F, 0.0)], "b": [(F, 2.0), (F, 1.0)]}, ticks=3)
    assert out == [(R, 3.0), (S, 1.0), (F, 1.0)]


def test_external_choice_generates_when_not_running_and_tries_candidates_in_order():
    tree = ExternalChoice("gen", Action("go"))
    out, world = run_both(
        tree,
        {"gen": [[3, 1, 2], [7], []], "go": [(F, 1.0), (R, 2.0), 3.0, (F, 4.0)]},
        ticks=4,
    )
    assert out == [(R, 3.0), (S, 3.0), (F, 4.0), (F, 0.0)]
    assert world.args["go"][0] == [3, 1, 1, 7]  # the running candidate 1 is resumed
    assert world.calls["gen"].tolist() == [3]  # not regenerated while running


def test_external_choice_with_condition_template():
    tree = ExternalChoice("gen", Condition("ok"))
    out, world = run_both(tree, {"gen": [[5, 6, 7]], "ok": [False, True]}, ticks=1)
    assert out == [(S, 0.0)]
    assert world.args["ok"][0] == [5, 6]


def test_q_choice_orders_by_q_and_learns_from_each_candidates_whole_run():
    tree = QChoice("gen", Action("go"), "key", epsilon=0.0, alpha=0.5, initial=0.0)
    out, world = run_both(
        tree,
        {"gen": [[0, 1]] * 3, "go": [(F, -2.0), 4.0, (R, 1.0), 3.0, (F, -6.0), 2.0]},
        keys={"key": [0, 0, 0]},
        ticks=4,
    )
    # t1 Q ties -> generator order: go(0) F (Q00 = -1), go(1) S (Q01 = 2)
    # t2 order [1, 0]: go(1) RUNNING; t3 resumed: S, run reward 1 + 3 (Q01 = 3)
    # t4 go(1) F -6 (Q01 = -1.5), go(0) S 2 (Q00 = 0.5)
    assert out == [(S, 2.0), (R, 1.0), (S, 3.0), (S, -4.0)]
    assert world.args["go"][0] == [0, 1, 1, 1, 1, 0]


def test_q_choice_q_values_after_the_table_above():
    from edlc.testing.scripted import ScriptWorld, leaf_roles, registry_for
    from edlc.xbt.reference import Interpreter

    tree = QChoice("gen", Action("go"), "key", epsilon=0.0, alpha=0.5, initial=0.0)
    scripts = {"gen": [[0, 1]] * 3, "go": [(F, -2.0), 4.0, (R, 1.0), 3.0, (F, -6.0), 2.0]}
    world = ScriptWorld.from_lists(scripts, 1, {"key": [0, 0, 0]})
    interp = Interpreter(tree, registry_for(leaf_roles(tree)))
    for _ in range(4):
        interp.tick(world.agent(0))
    assert interp.q_values("root") == {(0, 0): 0.5, (0, 1): -1.5}


@pytest.mark.parametrize("seed", range(6))
def test_q_choice_exploration_follows_the_documented_draws(seed):
    import numpy as np

    tree = QChoice("gen", Action("go"), "key", epsilon=0.5, initial=0.0)
    cands = [4, 5, 6]
    _, world = run_both(
        tree, {"gen": [cands] * 3, "go": [(F, 0.0)] * 9}, keys={"key": [0] * 3}, ticks=3, seed=seed
    )
    rng = np.random.default_rng(seed)
    for tick in range(3):  # one block rng.random((1, 2, 1)) per tick; Q stays 0 (ties)
        u0, u1 = rng.random((1, 2, 1))[0, :, 0]
        order = list(cands)
        if u0 < 0.5:
            order.insert(0, order.pop(min(int(u1 * 3), 2)))
        assert world.args["go"][0][3 * tick : 3 * tick + 3] == order


def test_plan_ranks_children_by_virtual_reward_then_runs_them_as_a_choice():
    tree = Plan((Action("a"), Action("b")))
    out, world = run_both(
        tree, {"a": [(F, 1.0), (S, 9.0)], "b": [5.0, (R, 0.5), (S, 0.5)]}, ticks=3
    )
    # t1 virtual a=1, b=5 -> b first: S 5; t2 virtual a=1, b=0.5 -> a F, then b R;
    # t3 resumed at b (no re-ranking): S
    assert out == [(S, 5.0), (R, 1.5), (S, 0.5)]
    assert world.calls["a"].tolist() == [1]  # virtual ticks do not advance the real scripts
    assert world.calls["b"].tolist() == [3]


def test_plan_ties_keep_child_order():
    tree = Plan((Action("a"), Action("b")))
    out, world = run_both(tree, {"a": [2.0], "b": [2.0]}, ticks=1)
    assert out == [(S, 2.0)]
    assert world.calls["b"].tolist() == [0]
