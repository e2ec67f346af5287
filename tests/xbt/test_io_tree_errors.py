"""Malformed tree files: one-line TreeFileError naming the file, the node path and the problem."""

from __future__ import annotations

from pathlib import Path

import pytest

from edlc.errors import EdlcError
from edlc.xbt.errors import TreeFileError
from edlc.xbt.io import NODE_TYPES, format_of, load, loads

DATA = Path(__file__).resolve().parent / "data"

# file -> the exact message after "<file>: "
EXPECTED = {
    "unknown_type.json": "bad/2/move: unknown node type 'externl_choice' (did you mean"
    " 'external_choice'? valid types: " + ", ".join(NODE_TYPES) + ")",
    "missing_children.json": "bad/2/move: sequence: missing field 'children'"
    " (a list of child nodes)",
    "missing_child.toml": "bad/guard: when: missing field 'child' (one child node)",
    "wrong_times.json": "bad/2/move: times: expected a positive integer, got 'x'",
    "unknown_field.json": "bad/2/move: unknown field 'generator' for external_choice"
    " (did you mean 'generate'? allowed: name, generate, child)",
    "bad_epsilon.json": "bad/2/move: epsilon: expected a number in [0, 1], got 1.5",
    "bad_policy.toml": "both: policy: expected 'all', 'any' or 'success_on_one', got 'some'",
    "template_not_leaf.json": "bad/2/move: child: expected an action or condition (the template"
    " called with each candidate), got a sequence",
    "bad_syntax.json": "line 5, column 5: invalid JSON: Expecting ',' delimiter",
    "bad_syntax.toml": "line 5, column 8: invalid TOML: Invalid value",
    "duplicate_field.json": "step: field 'leaf' given more than once",
    "wrong_version.json": "xbt: unsupported format version 2 (expected 1)",
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_file_message(name: str) -> None:
    path = DATA / name
    with pytest.raises(TreeFileError) as info:
        load(path)
    message = str(info.value)
    assert message == f"{path}: {EXPECTED[name]}"
    assert "\n" not in message
    assert isinstance(info.value, EdlcError)


def test_every_data_file_is_covered() -> None:
    # unknown_leaf.json is structurally fine: only check() against a registry rejects it.
    assert {p.name for p in DATA.iterdir()} == {*EXPECTED, "unknown_leaf.json"}
    load(DATA / "unknown_leaf.json")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[1, 2]", "expected an object at the top level, got a list"),
        ("{}", 'empty document: expected {"xbt": 1, "root": {...}} or a node'),
        ('{"xbt": 1}', "missing field 'root' (the root node)"),
        ('{"xbt": 1, "rot": {}}', "unknown top-level field 'rot' (did you mean 'root'? allowed:"),
        ('{"root": {"name": "r"}}', "r: missing field 'type' (valid types: action,"),
        ('{"root": []}', 'root: expected a node (an object with "type"), got a list'),
        ('{"type": 3}', "root: unknown node type 3 ("),
        ('{"type": "action", "leaf": ""}', "root: leaf: expected a leaf name"),
        ('{"type": "action", "leaf": "a", "name": "x/y"}', "root: name: expected a non-empty"),
        (
            '{"type": "sequence", "children": {}}',
            "root: children: expected a list of nodes, got an",
        ),
        ('{"type": "sequence", "children": [3]}', "root/0: expected a node"),
        ('{"type": "retry", "times": 0, "child": {"type": "action", "leaf": "a"}}', "got 0"),
        ('{"type": "retry", "times": true, "child": {"type": "action", "leaf": "a"}}', "got true"),
        ('{"type": "timeout", "ticks": 2.0, "child": {"type": "action", "leaf": "a"}}', "got 2.0"),
        (
            '{"type": "q_choice", "generate": "g", "key": "k", "initial": NaN,'
            ' "child": {"type": "action", "leaf": "a"}}',
            "root: initial: expected a finite number, got nan",
        ),
        ('{"type": "negate"}', "root: negate: missing field 'child' (one child node)"),
        ('{"type": "repeat", "child": {"type": "action", "leaf": "a"}}', "missing field 'times'"),
        ('{"xbt": "1", "root": {"type": "action", "leaf": "a"}}', "unsupported format version '1'"),
        ('{"root": {"type": "action", "leaf": "a"}, "description": 7}', "description: expected a"),
    ],
)
def test_structural_errors(text: str, expected: str) -> None:
    with pytest.raises(TreeFileError) as info:
        loads(text, filename="t.json")
    assert str(info.value).startswith("t.json: ")
    assert expected in str(info.value)


def test_nested_ids_use_names_and_indices() -> None:
    text = """
[root]
type = "sequence"
name = "top"

[[root.children]]
type = "action"
leaf = "a"

[[root.children]]
type = "choice"
name = "pick"

[[root.children.children]]
type = "action"
leaf = "a"

[[root.children.children]]
type = "negate"

[root.children.children.child]
type = "action"
"""
    with pytest.raises(
        TreeFileError, match=r"^x\.toml: top/pick/1/0: action: missing field 'leaf'$"
    ):
        loads(text, "toml", filename="x.toml")


def test_file_level_errors(tmp_path: Path) -> None:
    with pytest.raises(TreeFileError, match=r"\.yaml.*use \.json or \.toml"):
        format_of(tmp_path / "tree.yaml")
    binary = tmp_path / "tree.json"
    binary.write_bytes(b'{"type": "\xff"}')
    with pytest.raises(TreeFileError, match="not UTF-8 text"):
        load(binary)
    with pytest.raises(FileNotFoundError):
        load(tmp_path / "missing.json")
    with pytest.raises(TreeFileError, match="unknown tree format 'xml'"):
        loads("{}", "xml")  # type: ignore[arg-type]
