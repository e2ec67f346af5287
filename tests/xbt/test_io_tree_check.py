"""check(): structure of trees built in Python, and leaf names against registries."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from xbt_tree_strategies import nodes

from edlc.xbt.check import Problem, check, leaf_refs, tree_stats
from edlc.xbt.io import load
from edlc.xbt.leaves import LeafRegistry
from edlc.xbt.nodes import (
    Action,
    Choice,
    Condition,
    ExternalChoice,
    Parallel,
    QChoice,
    Repeat,
    Sequence,
    When,
    iter_nodes,
)

ROOT = Path(__file__).resolve().parents[2]
DATASETS = ROOT / "edlc" / "data" / "xbt"  # the bundled designs (the only copy)
RESCUE_ACTIONS = (
    "drop_off",
    "go",
    "go_learn",
    "home_visit",
    "pick_up",
    "target_home",
    "target_victim",
)


def rescue_names() -> LeafRegistry:
    """The rescue tree's leaf names, without implementations (the tree engine knows no world)."""
    registry = LeafRegistry()
    for name in RESCUE_ACTIONS:
        registry.add("action", name)
    for name in ("at_home", "carrying", "victim_located"):
        registry.add("condition", name)
    registry.add("generator", "candidate_edges")
    for name in ("current_node", "node_target"):
        registry.add("key", name)
    return registry


@pytest.mark.parametrize("name", ["rescue.json", "rescue.toml", "rescue-q.json"])
def test_rescue_trees_check_clean(name: str) -> None:
    tree = load((ROOT / "datasets" / "xbt" if name.endswith(".toml") else DATASETS) / name)
    assert check(tree) == []
    assert check(tree, rescue_names()) == []


def test_unknown_leaf_names_are_reported_with_node_id_and_known_names() -> None:
    tree = load(Path(__file__).parent / "data" / "unknown_leaf.json")
    problems = check(tree, rescue_names())
    assert [str(p) for p in problems] == [
        "robot/explore/move/0: unknown action 'gogo' (known: drop_off, go, go_learn, home_visit,"
        " pick_up, target_home, target_victim)"
    ]
    assert check(tree) == []  # structure only


def test_each_reference_is_checked_with_its_kind() -> None:
    registry = LeafRegistry()
    registry.add("condition", "c")
    registry.add("action", "a")
    root = Choice(
        name="r",
        nodes=(
            When(condition="a", child=Action("a")),
            Condition("a"),
            QChoice(generate="g", key="c", child=Action("zz"), name="m"),
            ExternalChoice(generate="c", child=Condition("c")),
        ),
    )
    messages = [str(p) for p in check(root, registry)]
    assert messages == [
        "r/0: condition: unknown condition 'a'; 'a' is a registered action (known: c)",
        "r/1: unknown condition 'a'; 'a' is a registered action (known: c)",
        "r/m: generate: unknown generator 'g' (known: none)",
        "r/m: key: unknown key 'c'; 'c' is a registered condition (known: none)",
        "r/m/0: unknown action 'zz' (known: a)",
        "r/3: generate: unknown generator 'c'; 'c' is a registered condition (known: none)",
    ]


def test_structure_problems_of_trees_built_in_python() -> None:
    root = Sequence(
        name="s",
        nodes=(
            Action("a", name="x"),
            Action("b", name="x"),
            Choice(nodes=()),
            Parallel(nodes=(Action("a"),), policy="most"),  # type: ignore[arg-type]
            Repeat(child=Action("a"), times=0),
            ExternalChoice(generate="g", child=Sequence(nodes=(Action("a"),))),
            QChoice(generate="g", key="k", child=Action("a"), epsilon=2.0),
            Action("a", name="p/q"),
        ),
    )
    got = [str(p) for p in check(root)]
    assert got == [
        "s/x: duplicate node id (give siblings distinct names)",
        "s/2: choice has no children",
        "s/3: policy: expected 'all', 'any' or 'success_on_one', got 'most'",
        "s/4: times: expected a positive integer, got 0",
        "s/5: child: expected an action or condition, got a sequence",
        "s/6: epsilon: expected a number in [0, 1], got 2.0",
        "s/p/q: name: expected a non-empty printable string without '/' or surrounding spaces,"
        " got 'p/q'",
    ]
    assert all(isinstance(p, Problem) for p in check(root))


@settings(max_examples=60, deadline=None)
@given(nodes)
def test_generated_trees_only_fail_on_ids_or_unknown_names(root) -> None:
    for problem in check(root):
        assert problem.message.startswith("duplicate node id")
    registry = LeafRegistry()
    for _, node in iter_nodes(root):
        for _, kind, name in leaf_refs(node):
            registry.add(kind, name)
    assert all(p.message.startswith("duplicate") for p in check(root, registry))
    count, leaves = tree_stats(root)
    assert count == len(list(iter_nodes(root)))
    assert 1 <= leaves <= count


def test_tree_stats_of_rescue() -> None:
    assert tree_stats(load(DATASETS / "rescue.json")) == (17, 7)
