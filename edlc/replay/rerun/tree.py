"""The run's XBT design as a graph in Rerun, coloured tick by tick from ``/xbt/trace``.

One ``GraphNodes`` node per tree node (node id = the tree's node id path, e.g.
``rescue-robot/explore/move``) and one directed ``GraphEdges`` edge per parent -> child, at
``xbt/tree/swarm<k>`` for each swarm (their trees one below the other). The positions are
computed here (:func:`layout_tree`, a tidy tree: the root on the left, depth to the right, the
leaves one row each in depth-first order, a parent in the middle of its first and last child),
so the viewer's force layout has nothing to do.

The design comes from the run's ``xbt/design.json`` attachment (else the ``design`` of the run
config); a run whose design cannot be read is drawn from the node ids of its trace.

Colours, per traced tick, from each robot's *last* visit of a node in that tick (the template
child of an external choice is visited once per candidate tried; its last visit is the outcome):

- the shares of the swarm's robots (those ticked in that tick) per status, blended:
  :data:`STATUS_COLORS` for succeeded, failed, running and inactive (halted), and
  :data:`UNVISITED` for the robots that did not reach the node; the label's second line counts
  them (``S3 F1 R0``, ``H2`` when halts were traced) and sums the visits' rewards (``r -155``);
- or, with ``robot``, that one robot's path: the nodes it visited in its status's colour, the
  others :data:`UNVISITED`; the label says the status and the reward.

A run without a trace has the tree uncoloured (no colours logged: the viewer's default),
labelled with the node kinds and names.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from edlc.record import schemas as S
from edlc.record.reader import Run

__all__ = [
    "DX",
    "DY",
    "STATUS_COLORS",
    "TREE_ENTITY",
    "UNVISITED",
    "TreeLayout",
    "TreeTicks",
    "design_layout",
    "layout_ids",
    "layout_tree",
    "robot_problem",
    "tree_ticks",
]

TREE_ENTITY = "xbt/tree"
"""The parent entity of the trees (one child ``swarm<k>`` per swarm)."""

DX = 190.0
"""Horizontal distance between depths (graph view units)."""
DY = 48.0
"""Vertical distance between leaf rows."""

STATUS_COLORS: dict[int, tuple[int, int, int]] = {
    int(S.XbtStatus.SUCCEEDED): (44, 160, 44),
    int(S.XbtStatus.FAILED): (214, 39, 40),
    int(S.XbtStatus.RUNNING): (23, 190, 207),
    int(S.XbtStatus.INACTIVE): (148, 103, 189),
}
"""Node colour per status code: green, red, cyan, purple (a halt traced as INACTIVE).

Running is not the usual amber: a blend of green and red (some robots succeeded, others failed)
is already orange-brown.
"""

UNVISITED = (110, 110, 110)
"""Colour of a node that no robot (or not the chosen robot) reached in the tick (dim grey)."""

_LETTER = {
    int(S.XbtStatus.SUCCEEDED): "S",
    int(S.XbtStatus.FAILED): "F",
    int(S.XbtStatus.RUNNING): "R",
    int(S.XbtStatus.INACTIVE): "H",
}
_CODES = list(STATUS_COLORS)  # status codes in the order of the count columns


@dataclass(frozen=True)
class TreeLayout:
    """A tree laid out for drawing.

    Attributes:
        ids: Node ids in depth-first pre-order.
        labels: Per node, its kind and name (e.g. ``when home: at_home``).
        parents: Per node, the index of its parent (``-1`` for the root).
        positions: Per node, ``(x, y)``: ``x`` = depth * :data:`DX`, ``y`` = row * :data:`DY`.
    """

    ids: list[str]
    labels: list[str]
    parents: list[int]
    positions: np.ndarray

    @property
    def edges(self) -> list[tuple[str, str]]:
        """``(parent id, child id)`` for every child, in pre-order."""
        return [(self.ids[p], self.ids[i]) for i, p in enumerate(self.parents) if p >= 0]

    @property
    def height(self) -> float:
        """The extent of the positions in y."""
        return float(np.ptp(self.positions[:, 1])) if len(self.ids) else 0.0


def _node_label(node: Any) -> str:
    """``kind name: detail``: a leaf, a guard's condition, a policy, ``no memory``, ...

    ``no memory`` / ``not synchronised`` mark the non-default sequences, choices and parallels.
    """
    kind = str(getattr(node, "kind", type(node).__name__.lower()))
    parts = [kind]
    name = getattr(node, "name", None)
    if name:
        parts.append(str(name))
    extra = [
        str(v)
        for v in (getattr(node, f, None) for f in ("leaf", "condition", "policy"))
        if isinstance(v, str) and v and v != name
    ]
    if getattr(node, "memory", None) is False:
        extra.append("no memory")
    if getattr(node, "synchronise", None) is False:
        extra.append("not synchronised")
    text = " ".join(parts)
    return f"{text}: {', '.join(extra)}" if extra else text


def _positions(parents: Sequence[int]) -> np.ndarray:
    """Tidy positions of a tree given in pre-order by its parent indices."""
    n = len(parents)
    kids: list[list[int]] = [[] for _ in range(n)]
    depth = np.zeros(n)
    for i, p in enumerate(parents):
        if p >= 0:
            kids[p].append(i)
            depth[i] = depth[p] + 1
    row = np.zeros(n)
    leaf = 0
    for i in range(n):  # pre-order: the leaves in order get consecutive rows
        if not kids[i]:
            row[i] = leaf
            leaf += 1
    for i in range(n - 1, -1, -1):  # a parent after all its descendants (reverse pre-order)
        if kids[i]:
            row[i] = (row[kids[i][0]] + row[kids[i][-1]]) / 2
    return np.stack([depth * DX, row * DY], axis=1) if n else np.zeros((0, 2))


def layout_tree(root: Any) -> TreeLayout:
    """Lay out a tree of :mod:`edlc.xbt.nodes` (any node kind: only ``children`` is used)."""
    from edlc.xbt.nodes import iter_nodes

    ids: list[str] = []
    labels: list[str] = []
    parents: list[int] = []
    index: dict[str, int] = {}
    for node_id, node in iter_nodes(root):
        parent = node_id.rsplit("/", 1)[0] if "/" in node_id else None
        index[node_id] = len(ids)
        ids.append(node_id)
        labels.append(_node_label(node))
        parents.append(index[parent] if parent is not None and parent in index else -1)
    return TreeLayout(ids, labels, parents, _positions(parents))


def layout_ids(ids: Sequence[str]) -> TreeLayout:
    """Lay out a tree known only by its node ids (in pre-order, as a trace's node table)."""
    ids = list(dict.fromkeys(str(i) for i in ids))
    index = {node_id: i for i, node_id in enumerate(ids)}
    parents = [index.get(i.rsplit("/", 1)[0], -1) if "/" in i else -1 for i in ids]
    labels = [i.rsplit("/", 1)[-1] for i in ids]
    return TreeLayout(ids, labels, parents, _positions(parents))


def design_layout(run: Run, trace_ids: Sequence[str] = ()) -> TreeLayout | None:
    """The layout of a run's design (attachment, else run config), else of its trace's node ids.

    ``None`` when the run has neither a readable design nor traced node ids.
    """
    from edlc.xbt.errors import XbtError
    from edlc.xbt.io import loads

    texts = []
    attached = run.attachments.get("xbt/design.json")
    if attached is not None:
        texts.append(attached.data.decode("utf-8", errors="replace"))
    recorded = run.config.get("design")
    if isinstance(recorded, str):
        texts.append(recorded)
    elif isinstance(recorded, dict):
        texts.append(json.dumps(recorded))
    for text in texts:
        try:
            layout = layout_tree(loads(text, "json", filename="<recorded design>").root)
        except (XbtError, ValueError, TypeError):
            continue
        if not trace_ids or set(map(str, trace_ids)) <= set(layout.ids):
            return layout
    return layout_ids(trace_ids) if len(trace_ids) else None


def trace_frame(run: Run) -> pd.DataFrame | None:
    """All ``edlc.XbtTrace`` rows of a run (every trace topic), or ``None`` without any."""
    frames = [run.frame(t) for t in run.topics_with_schema("edlc.XbtTrace")]
    frames = [f for f in frames if not f.empty]
    if not frames:
        return None
    if len(frames) == 1:
        return frames[0]
    for f in frames:
        f["node"] = f["node"].astype(str)
    return pd.concat(frames, ignore_index=True).sort_values("tick", kind="stable")


def trace_ids(trace: pd.DataFrame | None) -> list[str]:
    """The node ids of a trace (its node table's order, then any others in order of visit)."""
    if trace is None:
        return []
    col = trace["node"]
    if isinstance(col.dtype, pd.CategoricalDtype):
        return [str(c) for c in col.cat.categories]
    return [str(c) for c in pd.unique(col)]


def robot_problem(run: Run, robot: int) -> str | None:
    """Why ``robot`` cannot be shown in a run (no trace, out of range), or ``None``."""
    trace = trace_frame(run)
    if trace is None:
        return (
            f"--robot {robot}: the run has no /xbt/trace "
            "(record one with edlc simulate --trace-xbt)"
        )
    sizes = trace.groupby("swarm")["agent"].max()
    n = int(sizes.max()) + 1
    if robot < 0 or robot >= n:
        return f"--robot {robot}: the traced robots are 0..{n - 1}"
    return None


@dataclass
class TreeTicks:
    """The colours and labels of one swarm's tree per traced tick.

    Attributes:
        ticks: The traced ticks (sorted).
        colors: ``(len(ticks), nodes, 3)`` ``uint8``.
        labels: ``len(ticks) * nodes`` labels, tick-major.
        counts: ``(len(ticks), nodes, 4)`` robots per status (columns: succeeded, failed,
            running, inactive), from each robot's last visit in the tick.
        robots: Robots counted per tick (those that visited any node; 1 for one robot's path).
        rewards: ``(len(ticks), nodes)``: the summed reward of the counted visits.
    """

    ticks: np.ndarray
    colors: np.ndarray
    labels: list[str]
    counts: np.ndarray
    robots: np.ndarray
    rewards: np.ndarray


def _lookup(col: pd.Series, table: dict[str, int], default: int) -> np.ndarray:
    """``table[str(value)]`` (else ``default``) per value; per category for a categorical."""
    if isinstance(col.dtype, pd.CategoricalDtype):
        values = [table.get(str(c), default) for c in col.cat.categories] + [default]
        return np.array(values, np.int64)[col.cat.codes.to_numpy()]  # code -1 (missing): last
    return np.array([table.get(str(v), default) for v in col], np.int64)


def _status_codes(col: pd.Series) -> np.ndarray:
    """Status codes of a trace's status column (category names or codes)."""
    if pd.api.types.is_numeric_dtype(col.dtype):
        return col.to_numpy(np.int64)
    names = {s.name.lower(): int(s) for s in S.XbtStatus}
    return _lookup(col, names, int(S.XbtStatus.INACTIVE))  # the decoder's lower-case names


def tree_ticks(
    trace: pd.DataFrame, layout: TreeLayout, swarm: int, robot: int | None = None
) -> TreeTicks:
    """The per-tick colours and labels of ``swarm``'s tree (of ``robot``'s path if given)."""
    n = len(layout.ids)
    d = trace[trace["swarm"] == swarm]
    if robot is not None:
        d = d[d["agent"] == robot]
    index = {node_id: i for i, node_id in enumerate(layout.ids)}
    node = _lookup(d["node"], index, -1)
    frame = pd.DataFrame(
        {
            "tick": d["tick"].to_numpy(np.int64),
            "agent": d["agent"].to_numpy(np.int64),
            "node": node,
            "status": _status_codes(d["status"]),
            "reward": d["reward"].to_numpy(np.float64),
        }
    )
    ticks = np.unique(frame["tick"].to_numpy())
    robots = (
        frame.groupby("tick")["agent"].nunique().reindex(ticks).to_numpy(np.int64)
        if len(frame)
        else np.zeros(0, np.int64)
    )
    frame = frame[frame["node"] >= 0]
    rewards = np.zeros((len(ticks), n))
    counts = np.zeros((len(ticks), n, len(_CODES)), np.int64)
    if len(frame):
        row = np.searchsorted(ticks, frame["tick"].to_numpy())
        np.add.at(rewards, (row, frame["node"].to_numpy()), frame["reward"].to_numpy())
        last = frame.assign(row=row).drop_duplicates(["tick", "agent", "node"], keep="last")
        column = _CODE_COLUMN[last["status"].to_numpy()]
        np.add.at(counts, (last["row"].to_numpy(), last["node"].to_numpy(), column), 1)
    visited = counts.sum(axis=2)
    unvisited = np.maximum(robots[:, None] - visited, 0)
    palette = np.array([STATUS_COLORS[c] for c in _CODES], np.float64)
    total = np.maximum(robots, 1)[:, None, None].astype(np.float64)
    mix = counts @ palette + unvisited[:, :, None] * np.array(UNVISITED, np.float64)
    colors = np.rint(mix / total).clip(0, 255).astype(np.uint8)
    colors[robots == 0] = UNVISITED
    labels = []
    for t in range(len(ticks)):
        for i in range(n):
            labels.append(_tick_label(layout.labels[i], counts[t, i], rewards[t, i], robot))
    return TreeTicks(ticks, colors, labels, counts, robots, rewards)


_CODE_COLUMN = np.array([_CODES.index(int(c)) for c in S.XbtStatus], np.int64)
"""Status code -> its column in :attr:`TreeTicks.counts`."""


def _tick_label(base: str, counts: np.ndarray, reward: float, robot: int | None) -> str:
    """The node's label at one tick: its kind and name, then what the robots did there."""
    if not counts.any():
        return base
    value = f"r {reward:.4g}"
    if robot is not None:
        status = S.XbtStatus(_CODES[int(np.argmax(counts))]).name.lower()
        return f"{base}\n{status}, {value}"
    parts = [f"{_LETTER[c]}{int(k)}" for c, k in zip(_CODES, counts, strict=True)]
    if not counts[_CODES.index(int(S.XbtStatus.INACTIVE))]:
        parts = parts[:-1]
    return f"{base}\n{' '.join(parts)} · {value}"
