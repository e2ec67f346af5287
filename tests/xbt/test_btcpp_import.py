"""``edlc xbt import``: BehaviorTree.CPP v4 XML into XBT trees.

* The expected tick sequences of BT.CPP's own gtests (``tests/gtest_sequence.cpp``,
  ``gtest_fallback.cpp``, ``gtest_parallel.cpp`` at BehaviorTree/BehaviorTree.CPP 879522c), ported
  as a table: the gtest's tree written as XML, its leaves scripted (an ``AsyncActionTest`` is
  RUNNING until it is done, a ``ConditionTestNode`` returns what the test set), the root status
  BT.CPP asserts at every tick, which leaves are ticked, and which RUNNING leaf is halted (BT.CPP
  asserts it back to IDLE). Each row runs on both engines (:func:`xbt_traced.run_traced`).
* BT.CPP's example trees (``examples/t01``, ``t04``, ``t05``, ``test_files/Check.xml``) convert;
  those using what XBT lacks (blackboard ports, ``Script``, includes) are refused with one line.
* Bad input: one line naming the element and its line, exit 1, never a traceback.
* The rescue robot drawn as a BT.CPP tree (``datasets/xbt/rescue-btcpp.xml``) runs with
  ``edlc simulate --design`` and earns exactly the rewards of the bundled design.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner
from xbt_traced import run_traced

from edlc.cli.app import app
from edlc.xbt._tree import index_tree
from edlc.xbt.io import dump, load, loads
from edlc.xbt.io.btcpp import BtcppImportError, import_btcpp
from edlc.xbt.nodes import (
    Action,
    Choice,
    Condition,
    ExternalChoice,
    Negate,
    Node,
    Parallel,
    QChoice,
    Repeat,
    Retry,
    Sequence,
    Status,
    SuppressFailure,
    Timeout,
    iter_nodes,
)

S, F, R, H = Status.SUCCEEDED, Status.FAILED, Status.RUNNING, Status.INACTIVE
ROOT = Path(__file__).resolve().parents[2]
RESCUE_XML = ROOT / "datasets" / "xbt" / "rescue-btcpp.xml"
runner = CliRunner()


def xml(body: str, *trees: str) -> str:
    """A BT.CPP v4 document with ``body`` as MainTree (and more BehaviorTree elements)."""
    more = "".join(trees)
    return (
        '<root BTCPP_format="4" main_tree_to_execute="MainTree">\n'
        f'<BehaviorTree ID="MainTree">{body}</BehaviorTree>{more}\n</root>\n'
    )


C = '<Condition ID="{}"/>'.format
A = '<Action ID="{}"/>'.format

# (gtest, tree, scripts per call, root status per tick, leaves ticked per tick, halted per tick)
GTESTS = [
    (
        "SimpleSequenceTest.ConditionTrue",
        f"<Sequence>{C('condition')}{A('action')}</Sequence>",
        {"condition": [True], "action": [R]},
        [R],
        [{"condition", "action"}],
        [set()],
    ),
    (
        "SimpleSequenceTest.ConditionTurnToFalse",
        f"<Sequence>{C('condition')}{A('action')}</Sequence>",
        {"condition": [False, False], "action": []},
        [F, F],
        [{"condition"}, {"condition"}],
        [set(), set()],
    ),
    (
        "ComplexSequenceTest.ComplexSequenceConditionsTrue",
        f"<ReactiveSequence><Sequence>{C('condition_1')}{C('condition_2')}</Sequence>"
        f"{A('action_1')}</ReactiveSequence>",
        {"condition_1": [True], "condition_2": [True], "action_1": [R]},
        [R],
        [{"condition_1", "condition_2", "action_1"}],
        [set()],
    ),
    (
        "ComplexSequenceTest.ComplexSequenceConditions1ToFalse",
        f"<ReactiveSequence><Sequence>{C('condition_1')}{C('condition_2')}</Sequence>"
        f"{A('action_1')}</ReactiveSequence>",
        {"condition_1": [True, False], "condition_2": [True], "action_1": [R]},
        [R, F],
        [{"condition_1", "condition_2", "action_1"}, {"condition_1"}],
        [set(), {"action_1"}],
    ),
    (
        "ComplexSequenceTest.ComplexSequenceConditions2ToFalse",
        f"<ReactiveSequence><Sequence>{C('condition_1')}{C('condition_2')}</Sequence>"
        f"{A('action_1')}</ReactiveSequence>",
        {"condition_1": [True, True], "condition_2": [True, False], "action_1": [R]},
        [R, F],
        [{"condition_1", "condition_2", "action_1"}, {"condition_1", "condition_2"}],
        [set(), {"action_1"}],
    ),
    (
        "ComplexSequence2ActionsTest.ConditionsTrue",
        f"<Sequence><Sequence>{C('condition_1')}{A('action_1')}</Sequence>"
        f"<Sequence>{C('condition_2')}{A('action_2')}</Sequence></Sequence>",
        {"condition_1": [True], "action_1": [R, R, S], "condition_2": [True], "action_2": [R]},
        [R, R, R],
        [{"condition_1", "action_1"}, {"action_1"}, {"action_1", "condition_2", "action_2"}],
        [set(), set(), set()],
    ),
    (
        "SimpleSequenceWithMemoryTest.ConditionTurnToFalse",
        f"<SequenceWithMemory>{C('condition')}{A('action')}</SequenceWithMemory>",
        {"condition": [True, False], "action": [R, R]},
        [R, R],
        [{"condition", "action"}, {"action"}],  # the condition is not ticked again
        [set(), set()],
    ),
    (
        "ComplexSequenceWithMemoryTest.Conditions1ToFalse",
        f"<SequenceWithMemory><SequenceWithMemory>{C('condition_1')}{C('condition_2')}"
        f"</SequenceWithMemory><SequenceWithMemory>{A('action_1')}{A('action_2')}"
        "</SequenceWithMemory></SequenceWithMemory>",
        {"condition_1": [True, False], "condition_2": [True], "action_1": [R, R]},
        [R, R],
        [{"condition_1", "condition_2", "action_1"}, {"action_1"}],
        [set(), set()],
    ),
    (
        "SimpleFallbackTest.ConditionTrue",
        f"<Fallback>{C('condition')}{A('action')}</Fallback>",
        {"condition": [True], "action": []},
        [S],
        [{"condition"}],
        [set()],
    ),
    (
        "SimpleFallbackTest.ConditionChangeWhileRunning",
        f"<Fallback>{C('condition')}{A('action')}</Fallback>",
        {"condition": [False, True], "action": [R, R]},
        [R, R],
        [{"condition", "action"}, {"action"}],
        [set(), set()],
    ),
    (
        "ReactiveFallbackTest.Condition1ToTrue",
        f"<ReactiveFallback>{C('condition_1')}{C('condition_2')}{A('action_1')}</ReactiveFallback>",
        {"condition_1": [False, True], "condition_2": [False], "action_1": [R]},
        [R, S],
        [{"condition_1", "condition_2", "action_1"}, {"condition_1"}],
        [set(), {"action_1"}],
    ),
    (
        "ReactiveFallbackTest.Condition2ToTrue",
        f"<ReactiveFallback>{C('condition_1')}{C('condition_2')}{A('action_1')}</ReactiveFallback>",
        {"condition_1": [False, False], "condition_2": [False, True], "action_1": [R]},
        [R, S],
        [{"condition_1", "condition_2", "action_1"}, {"condition_1", "condition_2"}],
        [set(), {"action_1"}],
    ),
    (
        "ComplexFallbackWithMemoryTest.ConditionsTrue",
        f"<Fallback><Fallback>{C('condition_1')}{C('condition_2')}</Fallback>"
        f"<Fallback>{A('action_1')}{A('action_2')}</Fallback></Fallback>",
        {"condition_1": [True], "condition_2": [], "action_1": [], "action_2": []},
        [S],
        [{"condition_1"}],
        [set()],
    ),
    (
        "ComplexFallbackWithMemoryTest.Condition1False",
        f"<Fallback><Fallback>{C('condition_1')}{C('condition_2')}</Fallback>"
        f"<Fallback>{A('action_1')}{A('action_2')}</Fallback></Fallback>",
        {"condition_1": [False], "condition_2": [True], "action_1": [], "action_2": []},
        [S],
        [{"condition_1", "condition_2"}],
        [set()],
    ),
    (
        "ComplexFallbackWithMemoryTest.Conditions1ToTrue",
        f"<Fallback><Fallback>{C('condition_1')}{C('condition_2')}</Fallback>"
        f"<Fallback>{A('action_1')}{A('action_2')}</Fallback></Fallback>",
        {"condition_1": [False, True], "condition_2": [False], "action_1": [R, R]},
        [R, R],
        [{"condition_1", "condition_2", "action_1"}, {"action_1"}],
        [set(), set()],
    ),
    (
        "ComplexFallbackWithMemoryTest.Action1Failed",
        f"<Fallback><Fallback>{C('condition_1')}{C('condition_2')}</Fallback>"
        f"<Fallback>{A('action_1')}{A('action_2')}</Fallback></Fallback>",
        {"condition_1": [False], "condition_2": [False], "action_1": [R, R, F], "action_2": [R]},
        [R, R, R],
        [{"condition_1", "condition_2", "action_1"}, {"action_1"}, {"action_1", "action_2"}],
        [set(), set(), set()],
    ),
    (
        "SimpleParallelTest.ConditionsTrue",  # success_count 4 of 4 children
        f'<Parallel success_count="4">{C("condition_1")}{A("action_1")}{C("condition_2")}'
        f"{A('action_2')}</Parallel>",
        {"condition_1": [True], "action_1": [R, S], "condition_2": [True], "action_2": [R, R, S]},
        [R, R, S],
        [
            {"condition_1", "action_1", "condition_2", "action_2"},
            {"action_1", "action_2"},
            {"action_2"},
        ],
        [set(), set(), set()],
    ),
    (
        "SimpleParallelTest.Threshold_neg1",  # -1: all children
        f'<Parallel success_count="-1">{C("condition_1")}{A("action_1")}{C("condition_2")}'
        f"{A('action_2')}</Parallel>",
        {"condition_1": [True], "action_1": [R, S], "condition_2": [True], "action_2": [R, R, S]},
        [R, R, S],
        [
            {"condition_1", "action_1", "condition_2", "action_2"},
            {"action_1", "action_2"},
            {"action_2"},
        ],
        [set(), set(), set()],
    ),
]


def leaf_names(tree: Node) -> dict[str, str]:
    """Node id -> leaf name of every leaf."""
    return {i: n.leaf for i, n in iter_nodes(tree) if isinstance(n, Action | Condition)}


@pytest.mark.parametrize(
    ("body", "scripts", "statuses", "ticked", "halted"),
    [row[1:] for row in GTESTS],
    ids=[row[0] for row in GTESTS],
)
def test_btcpp_gtest_tick_tables(body, scripts, statuses, ticked, halted):
    tree = import_btcpp(xml(body)).tree.root
    scripts = {k: [(v, 0.0) if isinstance(v, Status) else v for v in s] for k, s in scripts.items()}
    out, traces, _ = run_traced(tree, scripts, ticks=len(statuses))
    assert [status for status, _ in out] == statuses
    leaves = leaf_names(tree)
    for tick, trace in enumerate(traces):
        visited = {leaves[i] for i, s in trace if i in leaves and s is not H}
        stopped = {leaves[i] for i, s in trace if i in leaves and s is H}
        assert visited == ticked[tick], f"ticked, tick {tick}"
        assert stopped == halted[tick], f"halted, tick {tick}"


# --------------------------------------------------------------------------- the mapping
def test_node_by_node_mapping():
    body = (
        '<Sequence name="top">'
        "<SequenceWithMemory>" + A("a") + "</SequenceWithMemory>"
        "<ReactiveSequence>" + A("b") + "</ReactiveSequence>"
        "<Fallback>" + A("c") + "</Fallback>"
        "<ReactiveFallback>" + A("d") + "</ReactiveFallback>"
        '<Parallel success_count="1" failure_count="-1">' + A("e") + A("e2") + "</Parallel>"
        '<Parallel success_count="1" failure_count="1">' + A("f") + A("f2") + "</Parallel>"
        "<Inverter>" + A("g") + "</Inverter>"
        "<ForceSuccess>" + A("h") + "</ForceSuccess>"
        "<ForceFailure>" + A("i") + "</ForceFailure>"
        '<Repeat num_cycles="3">' + A("j") + "</Repeat>"
        '<RetryUntilSuccessful num_attempts="2">' + A("k") + "</RetryUntilSuccessful>"
        '<Timeout msec="250">' + A("l") + "</Timeout>"
        '<SaySomething message="hello" name="say"/>'
        "<IsDoorClosed/>"
        '<Action ID="go" generate="edges" name="move"/>'
        '<Action ID="go2" generate="edges" key="node" epsilon="0.2"/>'
        "</Sequence>"
    )
    models = '<TreeNodesModel><Condition ID="IsDoorClosed"/></TreeNodesModel>'
    imported = import_btcpp(xml(body, models), tick_ms=100)
    root = imported.tree.root
    assert isinstance(root, Sequence) and root.memory and root.name == "top"
    kids = root.nodes
    assert kids[0] == Sequence((Action("a"),))
    assert kids[1] == Sequence((Action("b"),), memory=False)
    assert kids[2] == Choice((Action("c"),))
    assert kids[3] == Choice((Action("d"),), memory=False)
    assert kids[4] == Parallel((Action("e"), Action("e2")), "any")
    assert kids[5] == Parallel((Action("f"), Action("f2")), "success_on_one")
    assert kids[6] == Negate(Action("g"))
    assert kids[7] == SuppressFailure(Action("h"))
    assert kids[8] == Negate(SuppressFailure(Negate(Action("i"))))
    assert kids[9] == Repeat(Action("j"), 3)
    assert kids[10] == Retry(Action("k"), 2)
    assert kids[11] == Timeout(Action("l"), 3)  # ceil(250 / 100)
    assert kids[12] == Action("SaySomething(message=hello)", name="say")
    assert kids[13] == Condition("IsDoorClosed")
    assert kids[14] == ExternalChoice("edges", Action("go"), name="move")
    assert kids[15] == QChoice("edges", Action("go2"), "node", epsilon=0.2)
    notes = "\n".join(imported.notes)
    for needle in ("SequenceWithMemory", "Parallel", "ForceFailure", "Repeat", "RetryUntil"):
        assert needle in notes
    assert all(note.startswith("line 2: ") for note in imported.notes)
    assert loads(dump(imported.tree)) == imported.tree  # a valid XBT file


def test_subtrees_inline_and_main_tree_to_execute():
    text = (
        '<root BTCPP_format="4" main_tree_to_execute="Main">'
        '<BehaviorTree ID="Other"><Action ID="unused"/></BehaviorTree>'
        '<BehaviorTree ID="Main"><Sequence><SubTree ID="Door" name="door"/><Door/>'
        "</Sequence></BehaviorTree>"
        '<BehaviorTree ID="Door"><Fallback><Action ID="open"/></Fallback></BehaviorTree>'
        "</root>"
    )
    tree = import_btcpp(text).tree
    assert tree.name == "Main"
    door = Choice((Action("open"),), name="door")
    assert tree.root == Sequence((door, Choice((Action("open"),), name="Door")))


def test_metadata_attributes_are_ignored():
    """What BT.CPP's WriteTreeToXML and Groot2 add: _uid, _fullpath, project_name, ..."""
    text = (
        '<root BTCPP_format="4" project_name="P" main_tree_to_execute="M">'
        '<BehaviorTree ID="M" _fullpath="" _description="d"><Sequence name="s" _uid="1">'
        '<SubTree ID="T" _fullpath="s/T" _autoremap="true" _uid="2"/>'
        '<Action ID="a" name="a" _uid="3"/></Sequence></BehaviorTree>'
        '<BehaviorTree ID="T" _fullpath="T"><Action ID="b" _uid="4"/></BehaviorTree></root>'
    )
    tree = import_btcpp(text).tree.root
    assert tree == Sequence((Action("b", name="T"), Action("a", name="a")), name="s")


# --------------------------------------------------------------------------- BT.CPP's examples
T01 = """
 <root BTCPP_format="4" >
     <BehaviorTree ID="MainTree">
        <Sequence name="root_sequence">
            <CheckBattery   name="battery_ok"/>
            <OpenGripper    name="open_gripper"/>
            <ApproachObject name="approach_object"/>
            <CloseGripper   name="close_gripper"/>
        </Sequence>
     </BehaviorTree>
 </root>
"""
T04 = """
 <root BTCPP_format="4" >
     <BehaviorTree ID="MainTree">
        <ReactiveSequence name="root">
            <BatteryOK/>
            <Sequence>
                <SaySomething   message="mission started..." />
                <MoveBase       goal="1;2;3"/>
                <SaySomething   message="mission completed!" />
            </Sequence>
        </ReactiveSequence>
     </BehaviorTree>
 </root>
"""
T05 = """
<root BTCPP_format="4">
    <BehaviorTree ID="MainTree">
        <Sequence>
            <Fallback>
                <Inverter>
                    <IsDoorClosed/>
                </Inverter>
                <SubTree ID="DoorClosed"/>
            </Fallback>
            <PassThroughDoor/>
        </Sequence>
    </BehaviorTree>
    <BehaviorTree ID="DoorClosed">
        <Fallback>
            <OpenDoor/>
            <RetryUntilSuccessful num_attempts="5">
                <PickLock/>
            </RetryUntilSuccessful>
            <SmashDoor/>
        </Fallback>
    </BehaviorTree>
</root>
"""
CHECK = """<root>
    <BehaviorTree ID="CheckStatus">
        <SequenceWithMemory>
            <Action ID="CheckBattery"/>
            <Action ID="CheckTemperature"/>
        </SequenceWithMemory>
    </BehaviorTree>
</root>
"""
T02 = """
 <root BTCPP_format="4" >
     <BehaviorTree ID="MainTree">
        <Sequence name="root">
            <SaySomething     message="hello" />
            <SaySomething2    message="this works too" />
            <ThinkWhatToSay   text="{the_answer}"/>
            <SaySomething2    message="{the_answer}" />
        </Sequence>
     </BehaviorTree>
 </root>
"""
T06 = """
<root BTCPP_format="4">
    <BehaviorTree ID="MainTree">
        <Sequence>
            <Script code=" move_goal='1;2;3' " />
            <SubTree ID="MoveRobot" target="{move_goal}" result="{move_result}" />
        </Sequence>
    </BehaviorTree>
</root>
"""
SUBTREE_TEST = """<root BTCPP_format="4">

    <include path="Check.xml" />
    <include path="subtrees/Talk.xml" />
</root>
"""


def test_btcpp_example_trees_convert():
    t01 = import_btcpp(T01).tree
    assert t01.name == "MainTree"
    assert t01.root == Sequence(
        (
            Action("CheckBattery", name="battery_ok"),
            Action("OpenGripper", name="open_gripper"),
            Action("ApproachObject", name="approach_object"),
            Action("CloseGripper", name="close_gripper"),
        ),
        name="root_sequence",
    )
    t04 = import_btcpp(T04).tree.root
    assert t04 == Sequence(
        (
            Action("BatteryOK"),
            Sequence(
                (
                    Action("SaySomething(message=mission started...)"),
                    Action("MoveBase(goal=1;2;3)"),
                    Action("SaySomething(message=mission completed!)"),
                )
            ),
        ),
        memory=False,
        name="root",
    )
    t05 = import_btcpp(T05, main="MainTree").tree.root  # the example's createTree("MainTree")
    door = Choice(
        (Action("OpenDoor"), Retry(Action("PickLock"), 5), Action("SmashDoor")), name="DoorClosed"
    )
    assert t05 == Sequence(
        (Choice((Negate(Action("IsDoorClosed")), door)), Action("PassThroughDoor"))
    )
    check = import_btcpp(CHECK)
    assert check.tree.root == Sequence((Action("CheckBattery"), Action("CheckTemperature")))
    assert check.notes and "SequenceWithMemory" in check.notes[0]


@pytest.mark.parametrize(
    ("text", "line", "needle"),
    [
        (T02, 7, "<ThinkWhatToSay>: text='{the_answer}': blackboard ports are not supported"),
        (T06, 5, "<Script>: BT.CPP node not supported"),
        (SUBTREE_TEST, 3, "<include>: includes are not supported"),
    ],
    ids=["t02_blackboard", "t06_script", "subtree_test_include"],
)
def test_btcpp_examples_beyond_the_subset_are_refused(text, line, needle):
    with pytest.raises(BtcppImportError) as info:
        import_btcpp(text, filename="ex.xml")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"ex.xml: line {line}: "), message
    assert needle in message


# --------------------------------------------------------------------------- bad input
DEEP = "<root><BehaviorTree ID='M'>" + "<Inverter>" * 5000 + "<A/>" + "</Inverter>" * 5000
DEEP += "</BehaviorTree></root>"
CHAIN = "<root main_tree_to_execute='T0'>" + "".join(
    f"<BehaviorTree ID='T{i}'><Inverter><SubTree ID='T{i + 1}'/></Inverter></BehaviorTree>"
    for i in range(120)
)
CHAIN += "<BehaviorTree ID='T120'><A/></BehaviorTree></root>"

BAD = [
    (DEEP, 1, "more than 99 nodes deep"),
    (CHAIN, 1, "more than 99 nodes deep"),
    ("<root><BehaviorTree ID='M'><Sequence></BehaviorTree></root>", 1, "malformed XML"),
    ("<root BTCPP_format='3'><BehaviorTree ID='M'><A/></BehaviorTree></root>", 1, "version 4"),
    ("<tree/>", 1, "expected <root>"),
    ("<root>\n<BehaviorTree ID='M'>\n  <IfThenElse/>\n</BehaviorTree></root>", 3, "<IfThenElse>"),
    ("<root><BehaviorTree ID='M'><Sequence foo='1'/></BehaviorTree></root>", 1, "'foo'"),
    ("<root><BehaviorTree ID='M'><A _skipIf='x'/></BehaviorTree></root>", 1, "'_skipIf'"),
    (
        "<root><BehaviorTree ID='M'>\n<Parallel success_count='3'><A/><B/><C/><D/></Parallel>"
        "</BehaviorTree></root>",
        2,
        "maps onto no XBT policy",
    ),
    (
        "<root><BehaviorTree ID='M'><Repeat num_cycles='-1'><A/></Repeat></BehaviorTree></root>",
        1,
        "forever",
    ),
    (
        "<root><BehaviorTree ID='M'><Repeat num_cycles='x'><A/></Repeat></BehaviorTree></root>",
        1,
        "integer",
    ),
    ("<root><BehaviorTree ID='M'><Repeat><A/></Repeat></BehaviorTree></root>", 1, "'num_cycles'"),
    (
        "<root><BehaviorTree ID='M'><Timeout msec='10'><A/></Timeout></BehaviorTree></root>",
        1,
        "--tick-ms",
    ),
    (
        "<root><BehaviorTree ID='M'><Inverter><A/><B/></Inverter></BehaviorTree></root>",
        1,
        "exactly one",
    ),
    ("<root><BehaviorTree ID='M'><SubTree ID='X'/></BehaviorTree></root>", 1, "no BehaviorTree"),
    ("<root><BehaviorTree ID='M'><SubTree ID='M'/></BehaviorTree></root>", 1, "recursion"),
    (
        "<root><BehaviorTree ID='M'><A/></BehaviorTree><BehaviorTree ID='N'><A/>"
        "</BehaviorTree></root>",
        1,
        "main_tree_to_execute",
    ),
    ("<root main_tree_to_execute='Z'><BehaviorTree ID='M'><A/></BehaviorTree></root>", 1, "'Z'"),
    (
        "<root><BehaviorTree ID='M'><MyControl><A/></MyControl></BehaviorTree></root>",
        1,
        "custom control",
    ),
    ("<root><BehaviorTree ID='M'><Action/></BehaviorTree></root>", 1, "'ID'"),
    ("<root><BehaviorTree ID='M'><A p='x/y'/></BehaviorTree></root>", 1, "without '/'"),
    ("<root><BehaviorTree ID='M'><A key='k'/></BehaviorTree></root>", 1, "'generate'"),
    (
        "<root><BehaviorTree ID='M'><Sequence><A/><B name='0'/></Sequence></BehaviorTree></root>",
        None,
        "duplicate node id",
    ),
]


@pytest.mark.parametrize(
    ("text", "line", "needle"), BAD, ids=[f"{i}-{b[2]}" for i, b in enumerate(BAD)]
)
def test_bad_input_is_one_line_naming_the_element_and_line(text, line, needle):
    with pytest.raises(BtcppImportError) as info:
        import_btcpp(text, filename="bad.xml")
    message = str(info.value)
    assert "\n" not in message
    where = f"bad.xml: line {line}: " if line is not None else "bad.xml: "
    assert message.startswith(where), message
    assert needle in message, message


def test_the_deepest_importable_tree_loads_back():
    text = "<root><BehaviorTree ID='M'>" + "<Inverter>" * 98 + "<A/>" + "</Inverter>" * 98
    tree = import_btcpp(text + "</BehaviorTree></root>").tree  # 99 nodes deep
    assert loads(dump(tree)) == tree
    with pytest.raises(BtcppImportError, match="more than 99 nodes deep"):
        import_btcpp(text.replace("<A/>", "<Inverter><A/></Inverter>") + "</BehaviorTree></root>")


# --------------------------------------------------------------------------- the command
def test_cli_import_writes_json_or_toml_and_prints_notes(tmp_path: Path):
    src = tmp_path / "check.xml"
    src.write_text(CHECK, encoding="utf-8")
    for suffix in ("json", "toml"):
        out = tmp_path / f"check.{suffix}"
        result = runner.invoke(app, ["xbt", "import", str(src), "-o", str(out)])
        assert result.exit_code == 0, result.output
        assert result.stdout == f"ok: {src} -> {out}\n"
        assert result.stderr.startswith(f"note: {src}: line 3: <SequenceWithMemory>: ")
        assert load(out).root == Sequence((Action("CheckBattery"), Action("CheckTemperature")))
    shown = runner.invoke(app, ["xbt", "import", str(src)])
    assert json.loads(shown.stdout)["root"]["type"] == "sequence"


@pytest.mark.parametrize(
    ("content", "suffix", "needle"),
    [
        ("<root><BehaviorTree ID='M'><Sequence></root>", ".json", "malformed XML"),
        ("<root><BehaviorTree ID='M'><Switch2/></BehaviorTree></root>", ".json", "<Switch2>"),
        ("<root><BehaviorTree ID='M'><A/></BehaviorTree></root>", ".yaml", "suffix"),
    ],
)
def test_cli_import_errors_are_one_line_and_exit_1(tmp_path: Path, content, suffix, needle):
    src = tmp_path / "bad.xml"
    src.write_text(content, encoding="utf-8")
    result = runner.invoke(app, ["xbt", "import", str(src), "-o", str(tmp_path / f"o{suffix}")])
    assert result.exit_code == 1
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], lines
    assert "Traceback" not in result.output


def test_cli_import_missing_file(tmp_path: Path):
    result = runner.invoke(app, ["xbt", "import", str(tmp_path / "none.xml")])
    assert result.exit_code == 1
    assert len(result.stderr.splitlines()) == 1 and result.stderr.startswith("error: ")


# --------------------------------------------------------------------------- the rescue robot
def test_the_rescue_robot_from_btcpp_xml_earns_the_bundled_rewards(here: Path):
    out = here / "rescue-bt.json"
    result = runner.invoke(app, ["xbt", "import", str(RESCUE_XML), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert result.stderr == ""  # every element maps exactly
    common = ["simulate", "-s", "small", "--set", "episodes=1", "--seed", "4", "--ticks", "30"]
    common += ["--engine", "batched", "--no-record", "--json"]
    imported = runner.invoke(app, [*common, "--design", str(out)])
    bundled = runner.invoke(app, common)
    assert imported.exit_code == 0 and bundled.exit_code == 0, imported.output + bundled.output
    rewards = json.loads(imported.stdout)["rewards"]
    assert rewards == json.loads(bundled.stdout)["rewards"]
    assert any(value != 0.0 for values in rewards.values() for value in values)
    compiled = runner.invoke(
        app, [*common[:-4], "--engine", "compiled", "--design", str(out), "-q", "--no-record"]
    )
    assert compiled.exit_code == 1
    assert len(compiled.stderr.splitlines()) == 1 and "compiled engine" in compiled.stderr


# --------------------------------------------------------------------------- property
def to_xml(node: Node) -> str:
    """The BT.CPP element of an XBT node of the importable subset (the test's own exporter)."""
    name = f' name="{node.name}"' if node.name else ""
    kids = "".join(to_xml(child) for child in node.children)
    if isinstance(node, Action):
        return f'<Action ID="{node.leaf}"{name}/>'
    if isinstance(node, Condition):
        return f'<Condition ID="{node.leaf}"{name}/>'
    if isinstance(node, Sequence):
        tag = "Sequence" if node.memory else "ReactiveSequence"
    elif isinstance(node, Choice):
        tag = "Fallback" if node.memory else "ReactiveFallback"
    elif isinstance(node, Parallel):
        success, failure = {"all": (-1, 1), "any": (1, -1), "success_on_one": (1, 1)}[node.policy]
        counts = f'success_count="{success}" failure_count="{failure}"'
        return f"<Parallel{name} {counts}>{kids}</Parallel>"
    elif isinstance(node, Negate):
        tag = "Inverter"
    elif isinstance(node, SuppressFailure):
        tag = "ForceSuccess"
    elif isinstance(node, Repeat):
        return f'<Repeat{name} num_cycles="{node.times}">{kids}</Repeat>'
    elif isinstance(node, Retry):
        return (
            f'<RetryUntilSuccessful{name} num_attempts="{node.times}">{kids}</RetryUntilSuccessful>'
        )
    else:
        assert isinstance(node, Timeout)
        return f'<Timeout{name} msec="{node.ticks * 50}">{kids}</Timeout>'
    return f"<{tag}{name}>{kids}</{tag}>"


@st.composite
def importable(draw: st.DrawFn, depth: int = 0) -> Node:
    """A random tree of the node types BT.CPP XML maps exactly (sibling names unique)."""
    leaf_kinds = ["action", "condition"]
    kinds = leaf_kinds if depth >= 4 else [*leaf_kinds, "seq", "choice", "par", "dec", "dec"]
    kind = draw(st.sampled_from(kinds))
    name = draw(st.sampled_from([None, None, "n", "m"]))
    if kind == "action":
        return Action(draw(st.sampled_from(["go", "Say(message=hi)", "x_1"])), name=name)
    if kind == "condition":
        return Condition(draw(st.sampled_from(["ok", "near"])), name=name)
    if kind == "dec":
        child = draw(importable(depth + 1))
        which = draw(st.sampled_from(["negate", "suppress", "repeat", "retry", "timeout"]))
        times = draw(st.integers(1, 4))
        return {
            "negate": Negate(child, name=name),
            "suppress": SuppressFailure(child, name=name),
            "repeat": Repeat(child, times, name=name),
            "retry": Retry(child, times, name=name),
            "timeout": Timeout(child, times, name=name),
        }[which]
    lo = 2 if kind == "par" else 0
    kids = draw(st.lists(importable(depth + 1), min_size=lo, max_size=3))
    seen: set[str] = set()
    unique = []
    for kid in kids:  # the importer keeps the first of two equal sibling names, so does this
        if kid.name in seen:
            kid = dataclasses.replace(kid, name=None)
        seen.add(kid.name or "")
        unique.append(kid)
    kids_t = tuple(unique)
    if kind == "seq":
        return Sequence(kids_t, memory=draw(st.booleans()), name=name)
    if kind == "choice":
        return Choice(kids_t, memory=draw(st.booleans()), name=name)
    policy = draw(st.sampled_from(["all", "any", "success_on_one"]))
    return Parallel(kids_t, policy, name=name)


@settings(max_examples=150, deadline=None)
@given(importable())
def test_exported_xml_imports_back_to_the_same_tree(tree: Node):
    index_tree(tree)  # a valid tree (names are never digits, so ids cannot collide)
    text = f'<root BTCPP_format="4"><BehaviorTree ID="T">{to_xml(tree)}</BehaviorTree></root>'
    assert import_btcpp(text, tick_ms=50).tree.root == tree
