"""Renderers: text snapshot, Mermaid ids, DOT accepted by Graphviz, SCEL terms."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from hypothesis import given, settings
from xbt_tree_strategies import nodes

from edlc.xbt.io import load
from edlc.xbt.nodes import (
    Action,
    Choice,
    Condition,
    ExternalChoice,
    Negate,
    Node,
    Parallel,
    Plan,
    QChoice,
    Repeat,
    Retry,
    Sequence,
    SuppressFailure,
    Timeout,
    Until,
    When,
    node_ids,
)
from edlc.xbt.render import FORMATS, render, render_dot, render_mermaid, render_scel, render_text

DATASETS = Path(__file__).resolve().parents[2] / "datasets" / "xbt"
BUNDLED = Path(__file__).resolve().parents[2] / "edlc" / "data" / "xbt"

RESCUE_TEXT = """\
choice memory=true                                    rescue-robot
├── when at_home                                      rescue-robot/home
│   └── sequence memory=true                          rescue-robot/home/0
│       ├── action home_visit                         rescue-robot/home/0/0
│       └── when carrying                             rescue-robot/home/0/1
│           └── action drop_off                       rescue-robot/home/0/1/0
├── when victim_located                               rescue-robot/rescue
│   └── action pick_up                                rescue-robot/rescue/0
├── when carrying                                     rescue-robot/return
│   └── sequence memory=true                          rescue-robot/return/0
│       ├── action target_home                        rescue-robot/return/0/0
│       └── external_choice generate=candidate_edges  rescue-robot/return/0/move
│           └── action go                             rescue-robot/return/0/move/0
└── sequence memory=true                              rescue-robot/explore
    ├── action target_victim                          rescue-robot/explore/0
    └── external_choice generate=candidate_edges      rescue-robot/explore/move
        └── action go                                 rescue-robot/explore/move/0
"""

RESCUE_PLAIN = """\
choice memory=true "rescue-robot"
|-- when at_home "home"
|   `-- sequence memory=true
|       |-- action home_visit
|       `-- when carrying
|           `-- action drop_off
|-- when victim_located "rescue"
|   `-- action pick_up
|-- when carrying "return"
|   `-- sequence memory=true
|       |-- action target_home
|       `-- external_choice generate=candidate_edges "move"
|           `-- action go
`-- sequence memory=true "explore"
    |-- action target_victim
    `-- external_choice generate=candidate_edges "move"
        `-- action go
"""


@pytest.fixture(scope="module")
def rescue():
    return load(BUNDLED / "rescue.json")


def test_text_snapshot_of_rescue_tree(rescue) -> None:
    assert render_text(rescue) == RESCUE_TEXT
    assert render(rescue) == RESCUE_TEXT
    assert (DATASETS / "README.md").read_text().count(RESCUE_TEXT) == 1


def test_plain_text_without_ids(rescue) -> None:
    text = render_text(rescue, ids=False, unicode=False)
    assert text == RESCUE_PLAIN
    assert text.isascii()


def test_text_shows_parameters_of_every_kind() -> None:
    root = Parallel(
        policy="any",
        nodes=(
            Repeat(child=Action("a"), times=3),
            Retry(child=Condition("c"), times=2),
            Timeout(child=Until(condition="c", child=Action("a")), ticks=5),
            QChoice(generate="g", key="k", child=Action("go"), epsilon=0.25),
        ),
    )
    lines = render_text(root, ids=False).splitlines()
    assert lines == [
        "parallel policy=any",
        "├── repeat times=3",
        "│   └── action a",
        "├── retry times=2",
        "│   └── condition c",
        "├── timeout ticks=5",
        "│   └── until c",
        "│       └── action a",
        "└── q_choice generate=g key=k epsilon=0.25 alpha=0.5 initial=0.0",
        "    └── action go",
    ]


@settings(max_examples=60, deadline=None)
@given(nodes)
def test_text_and_mermaid_list_every_node_id_once_per_line(root: Node) -> None:
    ids = node_ids(root)
    text_lines = render_text(root).splitlines()
    assert len(text_lines) == len(ids)
    for line, node_id in zip(text_lines, ids, strict=True):
        assert line.endswith("  " + node_id)
    mermaid = render_mermaid(root)
    declared = re.findall(r'^  n(\d+)[\[({]+"(.*)"[\])}]+:::\w+$', mermaid, flags=re.MULTILINE)
    assert [int(number) for number, _ in declared] == list(range(len(ids)))
    for (_, label), node_id in zip(declared, ids, strict=True):
        assert '"' not in label and "<" not in label.replace("<br/>", "")
        escaped = node_id.replace("#", "#35;").replace('"', "#quot;")
        assert label.endswith("<br/>" + escaped.replace("<", "#lt;").replace(">", "#gt;"))
    assert len(re.findall(r"^  n\d+ --> n\d+$", mermaid, flags=re.MULTILINE)) == len(ids) - 1


def test_mermaid_of_rescue_contains_all_ids(rescue) -> None:
    mermaid = render_mermaid(rescue)
    assert mermaid.splitlines()[1] == "flowchart TD"
    for node_id in node_ids(rescue.root):
        assert f'<br/>{node_id}"' in mermaid
    assert '  n11[["external_choice generate=candidate_edges<br/>rescue-robot/return/0/move"]]' in (
        mermaid
    )


def _dot_svg(text: str) -> str:
    dot = shutil.which("dot")
    assert dot is not None
    done = subprocess.run(
        [dot, "-Tsvg"], input=text.encode(), capture_output=True, timeout=60, check=False
    )
    assert done.returncode == 0, done.stderr.decode()
    assert not done.stderr, done.stderr.decode()
    return done.stdout.decode()


needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz `dot` not installed")


@needs_dot
def test_dot_of_rescue_is_accepted_by_graphviz(rescue) -> None:
    text = render_dot(rescue)
    assert text.startswith('digraph "rescue" {')
    svg = _dot_svg(text)
    assert svg.count('class="node"') == 17
    assert svg.count('class="edge"') == 16
    for node_id in node_ids(rescue.root):
        assert f'"{node_id}"' in text


@needs_dot
@settings(max_examples=15, deadline=None)
@given(nodes)
def test_dot_of_random_trees_is_accepted_by_graphviz(root: Node) -> None:
    svg = _dot_svg(render_dot(root))
    assert svg.count('class="node"') == len(set(node_ids(root)))


def test_dot_escapes_quotes_and_backslashes() -> None:
    text = render_dot(Sequence(name='a"b\\c', nodes=(Action('x"y'),)))
    assert '"a\\"b\\\\c" -> "a\\"b\\\\c/0";' in text


SMALL = Choice(
    name="r",
    nodes=(
        When(condition="ready", child=Sequence(nodes=(Action("a"), Condition("c")))),
        Parallel(policy="all", nodes=(Action("b"), Negate(child=Action("d")))),
        ExternalChoice(generate="g", child=Action("go")),
    ),
)


def test_scel_term_of_a_small_tree() -> None:
    assert render_scel(SMALL) == (
        "[ready] (a ; qry(c)@self) ▷ all(b | negate(d)) ▷ (qry(g, ?X)@self. Σ x ∈ X. go(x))\n"
    )
    assert render_scel(SMALL, unicode=False) == (
        "[ready] (a ; qry(c)@self) |> all(b | negate(d)) |> (qry(g, ?X)@self. sum x in X. go(x))\n"
    )


def test_scel_of_decorators_and_annotated_choices() -> None:
    root = Sequence(
        nodes=(
            Until(condition="done", child=Repeat(child=Action("a"), times=2)),
            Retry(child=Timeout(child=SuppressFailure(child=Action("b")), ticks=4), times=3),
            Plan(nodes=(Action("p"), Action("q"))),
            QChoice(generate="g", key="k", child=Condition("ok"), epsilon=0.2, alpha=1.0),
            Sequence(nodes=()),
            Choice(nodes=(Action("only"),)),
        )
    )
    assert render_scel(root) == (
        "until[done](repeat[2](a)) ; retry[3](timeout[4](suppress_failure(b))) ; {plan}(p ▷ q)"
        " ; (qry(g, ?X)@self. qry(k, ?k)@self. Σ{Q(k, x), epsilon=0.2, alpha=1.0, initial=0.0}"
        " x ∈ X. qry(ok, x)@self) ; nil ; only\n"
    )


def test_scel_definitions_of_rescue(rescue) -> None:
    assert render_scel(rescue, definitions=True) == (
        "rescue-robot ≜ home ▷ rescue ▷ return ▷ explore\n"
        "home ≜ [at_home] (home_visit ; [carrying] drop_off)\n"
        "rescue ≜ [victim_located] pick_up\n"
        "return ≜ [carrying] (target_home ; move)\n"
        "move ≜ qry(candidate_edges, ?X)@self. Σ x ∈ X. go(x)\n"
        "explore ≜ target_victim ; move\n"
    )
    docs = (Path(__file__).resolve().parents[2] / "docs" / "xbt-scel.md").read_text()
    assert render_scel(rescue, definitions=True) in docs
    assert render_scel(rescue) in docs


def test_scel_definitions_fall_back_to_ids_on_name_clashes() -> None:
    root = Sequence(
        name="top",
        nodes=(
            Choice(name="step", nodes=(Action("a"), Action("b"))),
            Negate(name="inner", child=Choice(name="step", nodes=(Action("c"), Action("d")))),
            Choice(name="top", nodes=(Action("e"), Action("f"))),
        ),
    )
    assert render_scel(root, definitions=True, unicode=False) == (
        "top := step ; inner ; top/top\n"
        "step := a |> b\n"
        "inner := negate(top/inner/step)\n"
        "top/inner/step := c |> d\n"
        "top/top := e |> f\n"
    ).replace("top/inner/step", '"top/inner/step"').replace("top/top", '"top/top"')


def test_render_formats() -> None:
    for fmt in FORMATS:
        assert render(SMALL, fmt).endswith("\n")
    with pytest.raises(ValueError, match="png"):
        render(SMALL, "png")
