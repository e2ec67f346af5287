"""Round trips of tree files: canonical files and random trees of every node type, JSON and TOML."""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from xbt_tree_strategies import nodes, trees

from edlc.xbt import nodes as node_module
from edlc.xbt.io import NODE_TYPES, Tree, digest, dump, load, loads, save
from edlc.xbt.nodes import (
    Action,
    Choice,
    Decorator,
    ExternalChoice,
    Node,
    QChoice,
    Sequence,
    When,
    node_ids,
)

DATASETS = Path(__file__).resolve().parents[2] / "datasets" / "xbt"
BUNDLED = Path(__file__).resolve().parents[2] / "edlc" / "data" / "xbt"  # the only copy
CANONICAL = ["rescue.json", "rescue.toml", "rescue-q.json"]


def rescue_root(move: Node) -> Choice:
    return Choice(
        name="rescue-robot",
        nodes=(
            When(
                name="home",
                condition="at_home",
                child=Sequence(
                    nodes=(
                        Action(leaf="home_visit"),
                        When(condition="carrying", child=Action(leaf="drop_off")),
                    )
                ),
            ),
            When(name="rescue", condition="victim_located", child=Action(leaf="pick_up")),
            When(
                name="return",
                condition="carrying",
                child=Sequence(nodes=(Action(leaf="target_home"), move)),
            ),
            Sequence(name="explore", nodes=(Action(leaf="target_victim"), move)),
        ),
    )


@pytest.mark.parametrize("name", CANONICAL)
def test_canonical_files_dump_back_identically(name: str) -> None:
    path = (DATASETS if name.endswith(".toml") else BUNDLED) / name
    tree = load(path)
    assert dump(tree, "toml" if name.endswith(".toml") else "json") == path.read_text()


def test_rescue_tree_is_fig_1() -> None:
    move = ExternalChoice(name="move", generate="candidate_edges", child=Action(leaf="go"))
    tree = load(BUNDLED / "rescue.json")
    assert tree.root == rescue_root(move)
    assert tree.name == "rescue"
    assert load(DATASETS / "rescue.toml") == tree
    ids = node_ids(tree.root)
    assert "rescue-robot/return/0/move" in ids
    assert "rescue-robot/explore/move" in ids
    assert [i for i in ids if i.count("/") == 1] == [
        "rescue-robot/home",
        "rescue-robot/rescue",
        "rescue-robot/return",
        "rescue-robot/explore",
    ]


def test_rescue_q_differs_only_in_move() -> None:
    move = QChoice(
        name="move",
        generate="candidate_edges",
        key="node_target",
        epsilon=0.05,
        child=Action("go_learn"),
    )
    tree = load(BUNDLED / "rescue-q.json")
    assert tree.root == rescue_root(move)
    assert node_ids(tree.root) == node_ids(load(BUNDLED / "rescue.json").root)


def test_json_and_toml_forms_are_valid_for_their_parsers() -> None:
    tree = load(BUNDLED / "rescue-q.json")
    assert json.loads(dump(tree, "json"))["root"]["name"] == "rescue-robot"
    assert tomllib.loads(dump(tree, "toml"))["root"]["children"][3]["name"] == "explore"


@settings(max_examples=150, deadline=None)
@given(trees)
def test_random_trees_round_trip_json(tree: Tree) -> None:
    text = dump(tree, "json")
    assert loads(text, "json") == tree
    assert dump(loads(text), "json") == text  # sniffed format; canonical text is a fixed point


@settings(max_examples=150, deadline=None)
@given(trees)
def test_random_trees_round_trip_toml(tree: Tree) -> None:
    text = dump(tree, "toml")
    assert loads(text, "toml") == tree
    assert dump(loads(text, "toml"), "toml") == text


@settings(max_examples=50, deadline=None)
@given(nodes)
def test_bare_nodes_round_trip_and_json_toml_agree(node: Node) -> None:
    for fmt in ("json", "toml"):
        assert loads(dump(node, fmt), fmt) == Tree(node)  # type: ignore[arg-type]
    assert digest(loads(dump(node, "toml"), "toml")) == digest(node)


def test_schema_covers_every_node_class_and_field() -> None:
    classes = {
        obj
        for obj in vars(node_module).values()
        if isinstance(obj, type)
        and issubclass(obj, Node)
        and obj not in (Node, Decorator)
        and not obj.__name__.startswith("_")  # field bases of the decorators
    }
    assert {spec.cls for spec in NODE_TYPES.values()} == classes
    for kind, spec in NODE_TYPES.items():
        assert spec.cls.kind == kind
        attrs = {f.name for f in dataclasses.fields(spec.cls)} - {"name"}
        assert {f.attr for f in spec.fields} == attrs, kind


def test_optional_q_fields_take_the_class_defaults() -> None:
    text = (
        '{"type": "q_choice", "generate": "g", "key": "k", "epsilon": 0,'
        ' "child": {"type": "action", "leaf": "go"}}'
    )
    node = loads(text).root
    assert node == QChoice(generate="g", key="k", child=Action("go"), epsilon=0.0)
    assert isinstance(node.epsilon, float)
    assert '"alpha": 0.5' in dump(node)


def test_load_accepts_paths_str_paths_and_text(tmp_path: Path) -> None:
    tree = load(BUNDLED / "rescue.json")
    target = tmp_path / "copy.toml"
    save(tree, target)
    assert target.read_text().startswith("xbt = 1\n")
    assert load(str(target)) == tree
    assert load(target.read_text()) == tree  # multi-line text is parsed, not opened
    assert load(dump(tree)) == tree


def test_digest_ignores_document_metadata_but_not_structure() -> None:
    tree = load(BUNDLED / "rescue.json")
    assert digest(tree) == digest(Tree(tree.root, name="other"))
    assert digest(tree) != digest(load(BUNDLED / "rescue-q.json"))


def test_dump_rejects_unknown_formats_and_foreign_nodes() -> None:
    with pytest.raises(ValueError, match="yaml"):
        dump(Action("go"), "yaml")  # type: ignore[arg-type]

    @dataclasses.dataclass(frozen=True)
    class Custom(Node):
        kind = "custom"

    with pytest.raises(TypeError, match="Custom"):
        dump(Sequence(nodes=(Custom(),)))
