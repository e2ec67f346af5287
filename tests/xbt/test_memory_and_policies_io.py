"""``memory``, ``synchronise`` and the new parallel policies in files, checks and renderers.

Old files (without the fields) load with the defaults and dump back byte for byte, so the bundled
designs, their digests and the recordings that hold them are unchanged; the new values round-trip;
bad values are one-line errors; every renderer shows them (``xbt show`` always prints ``memory``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from edlc.xbt._tree import index_tree
from edlc.xbt.check import check
from edlc.xbt.errors import TreeFileError, XbtError
from edlc.xbt.io import digest, dump, load, loads
from edlc.xbt.nodes import Action, Choice, Parallel, Sequence
from edlc.xbt.render import render_dot, render_mermaid, render_scel, render_text

BUNDLED = Path(__file__).resolve().parents[2] / "edlc" / "data" / "xbt"

DESIGNS = ("rescue.json", "rescue-q.json")


@pytest.mark.parametrize("name", DESIGNS)
def test_bundled_designs_dump_back_without_the_new_fields(name: str) -> None:
    text = (BUNDLED / name).read_text(encoding="utf-8")
    tree = loads(text)
    assert dump(tree) == text
    # the digest as it was defined before the fields existed: the file's own root, compact
    root = json.dumps(json.loads(text)["root"], separators=(",", ":"), ensure_ascii=False)
    assert digest(tree) == hashlib.sha256(root.encode("utf-8")).hexdigest()
    assert '"memory"' not in text and '"synchronise"' not in text
    nodes = [n for n in _walk(tree.root) if isinstance(n, Sequence | Choice)]
    assert nodes and all(n.memory for n in nodes)


def test_defaults_are_left_out_and_other_values_written() -> None:
    a, b = Action("a"), Action("b")
    assert '"memory"' not in dump(Sequence((a, b), memory=True))
    assert '"memory": false' in dump(Sequence((a, b), memory=False))
    assert '"synchronise": false' in dump(Parallel((a, b), "all", synchronise=False))
    assert '"synchronise"' not in dump(Parallel((a, b), "success_on_one"))
    assert digest(Sequence((a, b))) != digest(Sequence((a, b), memory=False))


@settings(max_examples=60, deadline=None)
@given(
    memory=st.booleans(),
    policy=st.sampled_from(["all", "any", "success_on_one"]),
    sync=st.booleans(),
    fmt=st.sampled_from(["json", "toml"]),
)
def test_new_fields_round_trip(memory: bool, policy: str, sync: bool, fmt: str) -> None:
    sync = sync or policy != "all"
    par = Parallel((Action("p"), Action("q")), policy, synchronise=sync)  # type: ignore[arg-type]
    tree = Choice((Sequence((Action("a"), par), memory=memory), Action("z")), memory=not memory)
    assert loads(dump(tree, fmt), fmt).root == tree


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('{"type": "sequence", "memory": "no", "children": []}', "memory: expected true or false"),
        ('{"type": "choice", "memory": 0, "children": []}', "memory: expected true or false"),
        (
            '{"type": "parallel", "policy": "any", "synchronise": false, "children": []}',
            "synchronise: false needs policy 'all', got 'any'",
        ),
        (
            '{"type": "parallel", "policy": "all", "synchronise": 1, "children": []}',
            "synchronise: expected true or false",
        ),
    ],
)
def test_bad_values_are_one_line_errors(text: str, needle: str) -> None:
    with pytest.raises(TreeFileError) as info:
        loads(text, filename="t.json")
    assert "\n" not in str(info.value) and needle in str(info.value)


def test_engines_and_check_refuse_bad_values_built_in_python() -> None:
    bad = Parallel((Action("a"),), "any", synchronise=False)
    with pytest.raises(XbtError, match="synchronise=false needs policy 'all'"):
        index_tree(bad)
    assert [p.message for p in check(bad)] == ["synchronise: false needs policy 'all', got 'any'"]
    with pytest.raises(XbtError, match="memory must be true or false"):
        index_tree(Sequence((Action("a"),), memory="no"))  # type: ignore[arg-type]


def test_node_equality_includes_the_new_fields() -> None:
    """What the compiled engine relies on: it compares the design with the bundled one."""
    rescue = load(BUNDLED / "rescue.json").root
    assert isinstance(rescue, Choice)
    assert dataclasses.replace(rescue, memory=False) != rescue
    par = Parallel((Action("a"),), "all")
    assert dataclasses.replace(par, synchronise=False) != par
    assert dataclasses.replace(par, policy="success_on_one") != par


def test_renderers_show_memory_and_policies() -> None:
    tree = Sequence(
        (
            Choice((Action("a"), Action("b")), memory=False, name="pick"),
            Parallel((Action("c"), Action("d")), "all", synchronise=False),
            Parallel((Action("e"), Action("f")), "success_on_one"),
            Parallel((Action("g"), Action("h")), "any"),
        ),
        memory=False,
    )
    text = render_text(tree)
    assert text.splitlines()[0].split() == ["sequence", "memory=false", "root"]
    assert "choice memory=false" in text
    assert "parallel policy=all synchronise=false" in text
    assert "parallel policy=success_on_one " in text and "synchronise=true" not in text
    assert "parallel policy=any " in text
    assert "memory=false" in render_dot(tree) and "memory=false" in render_mermaid(tree)
    assert "synchronise=false" in render_dot(tree)
    scel = render_scel(tree)
    assert scel.startswith("{reactive}({reactive}(a ▷ b) ; all{unsynchronised}(c | d) ; ")
    assert "success_on_one(e | f)" in scel and "any(g | h)" in scel
    assert render_scel(Sequence((Action("x"),), memory=False)) == "x\n"  # one child: itself
    memory = render_text(Sequence((Action("a"),)))
    assert memory.splitlines()[0].split() == ["sequence", "memory=true", "root"]


def _walk(node):
    yield node
    for child in node.children:
        yield from _walk(child)
