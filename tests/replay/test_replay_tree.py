"""The XBT design in the Rerun view (``xbt/tree/swarm<k>``), read back with ``rerun.chunk``.

Small real runs (``edlc simulate --trace-xbt --engine batched``) are exported with ``edlc replay
--rrd``; the .rrd is read with rerun-sdk's own ``rerun.chunk.RrdReader`` and compared with what
the MCAP file says: the design attachment (node ids computed here from its JSON) and
``/xbt/trace`` (the shares recomputed here record by record).
"""

from __future__ import annotations

import json
import re
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner
from viewer_shots import screenshot, skip_without_vulkan

from edlc.cli.app import app
from edlc.record import read_run
from edlc.record.schemas import XbtStatus
from edlc.replay.rerun.tree import STATUS_COLORS, UNVISITED, layout_ids, layout_tree

runner = CliRunner()
ENTITY = "/xbt/tree/swarm0"


def _simulate(out: Path, *args: str) -> Path:
    r = runner.invoke(app, ["simulate", "-s", "small", "-q", "-o", str(out), *args])
    assert r.exit_code == 0, r.output
    return out


def _export(run: Path, rrd: Path, *args: str) -> Path:
    r = runner.invoke(app, ["replay", str(run), "--rrd", str(rrd), *args])
    assert r.exit_code == 0, r.output
    return rrd


@pytest.fixture(scope="module")
def traced(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """4 robots, 2 episodes x 12 ticks, every node visit on /xbt/trace."""
    out = tmp_path_factory.mktemp("traced") / "traced.mcap"
    return _simulate(out, "--robots", "4", "--episodes", "2", "--ticks", "12",
                     "--engine", "batched", "--trace-xbt")  # fmt: skip


@pytest.fixture(scope="module")
def traced_rrd(traced: Path) -> Path:
    return _export(traced, traced.with_suffix(".rrd"))


def _entity(rrd: Path, entity: str) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(the static components, the temporal rows by tick) of one entity of the recording."""
    from rerun.chunk import RrdReader

    static: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    for chunk in RrdReader(str(rrd)).stream():
        if chunk.entity_path != entity:
            continue
        data = chunk.to_record_batch().to_pydict()
        if chunk.is_static:
            static.update({k: v[0] for k, v in data.items() if ":" in k})
        else:
            columns = list(data.values())
            rows += [
                {k: v[i] for k, v in zip(data, columns, strict=True)}
                for i in range(len(columns[0]))
            ]
    return static, sorted(rows, key=lambda row: row["tick"])


def _entities(rrd: Path) -> set[str]:
    from rerun.chunk import RrdReader

    return {chunk.entity_path for chunk in RrdReader(str(rrd)).stream()}


def _rgb(packed: int) -> tuple[int, int, int]:
    """Rerun's ``0xRRGGBBAA`` colour as RGB."""
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


def _design(run: Path) -> tuple[list[str], set[tuple[str, str]]]:
    """Node ids (pre-order) and parent -> child pairs of the recorded design, from its JSON."""
    doc = json.loads(read_run(run).attachments["xbt/design.json"].data)
    ids: list[str] = []
    edges: set[tuple[str, str]] = set()

    def walk(node: dict[str, Any], node_id: str) -> None:
        ids.append(node_id)
        kids = node.get("children") or ([node["child"]] if "child" in node else [])
        for i, kid in enumerate(kids):
            kid_id = f"{node_id}/{kid.get('name', i)}"
            edges.add((node_id, kid_id))
            walk(kid, kid_id)

    walk(doc["root"], doc["root"].get("name", "root"))
    return ids, edges


def _expected(run: Path, ids: list[str], robot: int | None = None) -> dict[int, Any]:
    """tick -> (colours, counts per node, reward per node), from the trace record by record."""
    trace = read_run(run).frame("/xbt/trace")
    trace = trace[trace["swarm"] == 0]
    if robot is not None:
        trace = trace[trace["agent"] == robot]
    out = {}
    for tick, g in trace.groupby("tick"):
        robots = g["agent"].nunique()
        last: dict[tuple[int, str], int] = {}
        reward: dict[str, float] = defaultdict(float)
        for agent, node, status, r in zip(g["agent"], g["node"], g["status"], g["reward"],
                                          strict=True):  # fmt: skip
            last[(int(agent), str(node))] = int(XbtStatus[str(status).upper()])
            reward[str(node)] += float(r)
        counts = {n: Counter(s for (_, m), s in last.items() if m == n) for n in ids}
        colors = []
        for n in ids:
            visited = sum(counts[n].values())
            mix = [(robots - visited) * c for c in UNVISITED]
            for status, k in counts[n].items():
                mix = [m + k * c for m, c in zip(mix, STATUS_COLORS[status], strict=True)]
            colors.append(tuple(int(np.rint(m / robots)) for m in mix))
        out[int(tick)] = (colors, counts, reward)
    return out


def test_one_graph_node_per_tree_node_and_edges_parent_to_child(
    traced: Path, traced_rrd: Path
) -> None:
    ids, edges = _design(traced)
    static, _ = _entity(traced_rrd, ENTITY)
    assert static["GraphNodes:node_ids"] == ids
    got = {(e["first"], e["second"]) for e in static["GraphEdges:edges"]}
    assert got == edges and len(static["GraphEdges:edges"]) == len(ids) - 1
    assert static["GraphEdges:graph_type"] == [2]  # directed
    xy = dict(zip(ids, map(tuple, static["GraphNodes:positions"]), strict=True))
    for parent, child in edges:  # a tree: each child one depth right of its parent
        assert xy[child][0] > xy[parent][0]
    leaves = [n for n in ids if not any(p == n for p, _ in edges)]
    rows = [xy[n][1] for n in leaves]
    assert rows == sorted(rows) and len(set(rows)) == len(rows)  # leaves in order, one row each


def test_colours_per_tick_are_the_status_shares_of_the_trace(
    traced: Path, traced_rrd: Path
) -> None:
    ids, _ = _design(traced)
    expected = _expected(traced, ids)
    _, rows = _entity(traced_rrd, ENTITY)
    assert [row["tick"] for row in rows] == sorted(expected) and len(rows) == 24
    kinds = set()
    for row in rows:
        colors, counts, reward = expected[row["tick"]]
        assert [_rgb(c) for c in row["GraphNodes:colors"]] == colors, row["tick"]
        for node, label in zip(ids, row["GraphNodes:labels"], strict=True):
            c = counts[node]
            kinds.update(c)
            if not c:
                assert "\n" not in label  # not reached: the kind and name only
                continue
            s, f, r = (c[XbtStatus.SUCCEEDED], c[XbtStatus.FAILED], c[XbtStatus.RUNNING])
            assert f"\nS{s} F{f} R{r}" in label, label
            assert label.endswith(f"r {reward[node]:.4g}"), label
    assert {XbtStatus.SUCCEEDED, XbtStatus.FAILED} <= kinds  # the run shows both


def test_the_labels_name_kind_and_name(traced_rrd: Path) -> None:
    _, rows = _entity(traced_rrd, ENTITY)
    first = [label.split("\n")[0] for label in rows[0]["GraphNodes:labels"]]
    assert first[0] == "choice rescue-robot"
    assert "when home: at_home" in first and "external_choice move" in first
    assert "action: go" in first


def test_one_robots_path(traced: Path, tmp_path: Path) -> None:
    ids, _ = _design(traced)
    rrd = _export(traced, tmp_path / "robot.rrd", "--robot", "2")
    _, rows = _entity(rrd, ENTITY)
    expected = _expected(traced, ids, robot=2)
    assert [row["tick"] for row in rows] == sorted(expected)
    names = {int(s): s.name.lower() for s in XbtStatus}
    for row in rows:
        colors, counts, reward = expected[row["tick"]]
        got = [_rgb(c) for c in row["GraphNodes:colors"]]
        assert got == colors
        for node, color, label in zip(ids, got, row["GraphNodes:labels"], strict=True):
            (status,) = counts[node] or [None]
            if status is None:
                assert color == UNVISITED and "\n" not in label
            else:
                assert color == STATUS_COLORS[status]
                assert label.endswith(f"\n{names[status]}, r {reward[node]:.4g}"), label


def test_a_run_without_trace_has_the_tree_uncoloured(tmp_path: Path) -> None:
    run = _simulate(tmp_path / "plain.mcap", "--robots", "3", "--episodes", "1", "--ticks", "6")
    rrd = _export(run, tmp_path / "plain.rrd")
    ids, _ = _design(run)
    static, rows = _entity(rrd, ENTITY)
    assert rows == []  # nothing per tick
    assert static["GraphNodes:node_ids"] == ids
    assert "GraphNodes:colors" not in static
    assert static["GraphNodes:labels"][0] == "choice rescue-robot"
    r = runner.invoke(app, ["replay", str(run), "--rrd", str(tmp_path / "x.rrd"), "--robot", "0"])
    assert r.exit_code == 1
    assert r.stderr.splitlines() == [
        "error: --robot 0: the run has no /xbt/trace (record one with edlc simulate --trace-xbt)"
    ]
    assert not (tmp_path / "x.rrd").exists()


def test_two_swarms_one_below_the_other(tmp_path: Path) -> None:
    run = _simulate(tmp_path / "two.mcap", "--robots", "3", "--episodes", "1", "--ticks", "4",
                    "-t", "oracle,dp", "--engine", "batched", "--trace-xbt")  # fmt: skip
    rrd = _export(run, tmp_path / "two.rrd")
    assert {"/xbt/tree/swarm0", "/xbt/tree/swarm1"} <= _entities(rrd)
    s0, r0 = _entity(rrd, "/xbt/tree/swarm0")
    s1, r1 = _entity(rrd, "/xbt/tree/swarm1")
    assert s0["GraphNodes:node_ids"] == s1["GraphNodes:node_ids"]
    assert min(y for _, y in s1["GraphNodes:positions"]) > max(
        y for _, y in s0["GraphNodes:positions"]
    )
    assert r0[0]["GraphNodes:labels"][0].startswith("swarm 0: choice rescue-robot\n")
    assert r1[0]["GraphNodes:labels"][0].startswith("swarm 1: choice rescue-robot\n")


def test_the_blueprint_has_the_tree_panel(traced_rrd: Path) -> None:
    from rerun.chunk import RrdReader

    reader = RrdReader(str(traced_rrd))
    views = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        data = chunk.to_record_batch().to_pydict()
        if "ViewBlueprint:class_identifier" in data:
            views += [
                (c[0], o[0])
                for c, o in zip(
                    data["ViewBlueprint:class_identifier"],
                    data["ViewBlueprint:space_origin"],
                    strict=True,
                )
            ]
    assert ("Graph", "xbt/tree") in views
    assert ("2D", "world") in views


@pytest.mark.parametrize("robot", ["4", "99"])
def test_a_robot_out_of_range_is_one_line(traced: Path, tmp_path: Path, robot: str) -> None:
    out = tmp_path / "x.rrd"
    r = runner.invoke(app, ["replay", str(traced), "--rrd", str(out), "--robot", robot])
    assert r.exit_code == 1
    assert r.stderr.splitlines() == [f"error: --robot {robot}: the traced robots are 0..3"]
    assert "Traceback" not in r.output and not out.exists()


def test_robot_options_outside_rerun_are_usage_errors(traced: Path) -> None:
    r = runner.invoke(app, ["replay", str(traced), "--robot", "1"])
    assert r.exit_code == 2 and "--robot" in r.stderr and "Traceback" not in r.output
    r = runner.invoke(app, ["replay", str(traced), "--rrd", "x.rrd", "--robot", "-1"])
    assert r.exit_code == 2 and "Traceback" not in r.output


def test_layout_is_a_tidy_tree() -> None:
    from edlc.xbt.nodes import Action, Choice, Condition, Sequence, When

    tree = Choice(
        (
            When("ready", Sequence((Condition("a"), Action("b")))),
            Action("c", name="last"),
        ),
        name="top",
    )
    layout = layout_tree(tree)
    assert layout.ids == ["top", "top/0", "top/0/0", "top/0/0/0", "top/0/0/1", "top/last"]
    assert layout.parents == [-1, 0, 1, 2, 2, 0]
    assert layout.labels[1] == "when: ready" and layout.labels[5] == "action last: c"
    xy = layout.positions
    assert list(xy[:, 0] / xy[1, 0]) == [0, 1, 2, 3, 3, 1]  # depth
    rows = xy[:, 1] / (xy[4, 1] - xy[3, 1])
    assert list(rows) == [1.25, 0.5, 0.5, 0, 1, 2]  # leaves 0, 1, 2; a parent between its ends
    assert layout.edges[0] == ("top", "top/0")
    # from the node ids alone (a run whose design cannot be read): the same shape
    bare = layout_ids(layout.ids)
    assert bare.parents == layout.parents and np.array_equal(bare.positions, xy)
    assert re.fullmatch(r"last", bare.labels[-1])


def test_labels_of_the_other_composites() -> None:
    from edlc.xbt.nodes import Action, Parallel, Sequence

    kids = (Action("a"), Action("b"))
    reactive = Sequence(kids, memory=False, name="guarded")
    assert layout_tree(reactive).labels[0] == "sequence guarded: no memory"
    loose = Parallel(kids, policy="all", synchronise=False)
    assert layout_tree(loose).labels[0] == "parallel: all, not synchronised"
    assert layout_tree(Parallel(kids, policy="any")).labels[0] == "parallel: any"


def test_the_tree_panel_in_a_headless_screenshot(traced: Path, tmp_path: Path) -> None:

    from PIL import Image

    png = tmp_path / "view.png"
    screenshot(traced, png)
    with Image.open(png) as img:
        pixels = np.asarray(img.convert("RGB"), dtype=np.int64)
    panel = pixels[60:860, 540:1190]  # the middle column of the default layout: the tree
    r, g, b = panel[..., 0], panel[..., 1], panel[..., 2]
    greenish = (g > r + 40) & (g > b + 40)  # succeeded, (44, 160, 44), anti-aliased text
    reddish = (r > g + 60) & (r > b + 60)  # failed, (214, 39, 40)
    assert greenish.sum() > 50 and reddish.sum() > 50


def test_the_tree_panel_in_the_live_view(tmp_path: Path) -> None:
    """``simulate --rerun-connect`` into a headless viewer, then a screenshot of its window."""
    import os
    import subprocess
    import time

    from PIL import Image
    from rerun.experimental import ViewerClient

    from edlc.replay.rerun.export import _free_port, _viewer_binary

    skip_without_vulkan()
    port = _free_port()
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    cmd = [str(_viewer_binary()), "--headless", "--hide-welcome-screen", "--port", str(port),
           "--window-size", "1600x900"]  # fmt: skip
    viewer = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              env={**os.environ, "RUST_LOG": "error"})  # fmt: skip
    try:
        client, deadline = None, time.monotonic() + 60
        while client is None:
            try:
                client = ViewerClient.connect(url)
                client.get_state()
            except Exception:
                client = None
                if time.monotonic() > deadline or viewer.poll() is not None:
                    pytest.skip("the headless Rerun viewer did not start")
                time.sleep(0.2)
        r = runner.invoke(app, ["simulate", "-s", "small", "--robots", "6", "--episodes", "1",
                                "--ticks", "30", "--trace-xbt", "-q", "-o",
                                str(tmp_path / "live.mcap"), "--rerun-connect", url])  # fmt: skip
        assert r.exit_code == 0, r.output
        client.set_time("tick", sequence=20, play_state="paused")
        time.sleep(6)  # the views load; the start-up notifications fade
        client.save_screenshot(str(tmp_path / "live.png"))
    finally:
        viewer.terminate()
        viewer.wait(timeout=10)
    with Image.open(tmp_path / "live.png") as img:
        panel = np.asarray(img.convert("RGB"), dtype=np.int64)[60:700, 540:1190]
    r_, g, b = panel[..., 0], panel[..., 1], panel[..., 2]
    assert ((g > r_ + 40) & (g > b + 40)).sum() > 50  # succeeded
    assert ((r_ > g + 60) & (r_ > b + 60)).sum() > 50  # failed
