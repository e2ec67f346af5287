"""Column-wise logging of a run's topics to a Rerun recording stream.

The entity paths are documented in :mod:`edlc.replay.rerun.export`.

One ``send_columns`` call per entity, partitioned per tick; timelines ``tick`` and ``sim_time``.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from edlc.record import schemas as S
from edlc.record.reader import Run, read_run
from edlc.replay.playback import ACTIVITY_NAMES
from edlc.replay.rerun.tree import (
    DY,
    TREE_ENTITY,
    TreeLayout,
    design_layout,
    trace_frame,
    trace_ids,
    tree_ticks,
)

__all__ = ["log_run", "teacher_names"]

_PALETTE = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (23, 190, 207),
    (188, 189, 34),
]
_ACTIVITY_COLORS = [
    (150, 150, 150),
    (44, 160, 44),
    (214, 39, 40),
    (230, 200, 40),
    (148, 103, 189),
]  # idle, home, rescue, return, explore
_LEVELS = {
    "debug": "DEBUG",
    "info": "INFO",
    "warning": "WARN",
    "error": "ERROR",
    "fatal": "CRITICAL",
    "unknown": "TRACE",
}


def teacher_names(run: Run) -> list[str]:
    """Names of the teacher indices of ``/swarm/state``.

    From the run config's ``teachers`` (teacher specs, as ``edlc.experiment`` labels them: a
    repeated spec gets ``#2``, ``#3``...), else the teachers of ``/episodes`` in order of
    appearance, else none.
    """
    listed = run.config.get("teachers")
    if isinstance(listed, list) and listed and all(isinstance(t, str) for t in listed):
        labels: list[str] = []
        for spec in listed:
            label, n = spec, 2
            while label in labels:
                label, n = f"{spec}#{n}", n + 1
            labels.append(label)
        return labels
    seen: list[str] = []
    for topic in run.topics_with_schema("edlc.EpisodeSummary"):
        for name in run.frame(topic)["teacher"].tolist():
            if name not in seen:
                seen.append(str(name))
    return seen


class _Logger:
    """Column-wise logging of one entity at a time, counting rows."""

    def __init__(self, rec: Any, dt_ns: int) -> None:
        import rerun as rr

        self.rr, self.rec, self.dt_ns = rr, rec, dt_ns
        self.rows: dict[str, int] = {}
        self.styled: set[str] = set()
        self.totals: dict[int, float] = {}  # running reward total per swarm

    def times(self, ticks: Any) -> list[Any]:
        ticks = np.asarray(ticks, dtype=np.int64)
        sim = (ticks * self.dt_ns).astype("timedelta64[ns]")
        return [
            self.rr.TimeColumn("tick", sequence=ticks),
            self.rr.TimeColumn("sim_time", duration=sim),
        ]

    def send(self, entity: str, ticks: Any, columns: Iterable[Any]) -> None:
        if len(ticks) == 0:
            return
        self.rec.send_columns(entity, indexes=self.times(ticks), columns=columns)
        self.rows[entity] = self.rows.get(entity, 0) + len(ticks)

    def scalars(self, entity: str, ticks: Any, values: Any) -> None:
        values = np.asarray(values, dtype=np.float64)
        self.send(entity, ticks, self.rr.Scalars.columns(scalars=values))

    def style(self, entity: str, color: tuple[int, int, int], name: str) -> None:
        """Static line colour and legend name of a Scalars entity (once per entity)."""
        if entity in self.styled:
            return
        self.styled.add(entity)
        self.rec.log(entity, self.rr.SeriesLines(colors=[color], names=[name]), static=True)

    def text(self, entity: str, ticks: Any, texts: list[str], levels: list[str]) -> None:
        self.send(entity, ticks, self.rr.TextLog.columns(text=texts, level=levels))


def _frames(run: Run, schema: str, table: str | None = None) -> list[tuple[str, pd.DataFrame]]:
    out = []
    for topic in run.topics_with_schema(schema):
        df = run.frame(topic, table) if table else run.frame(topic)
        if not df.empty:
            out.append((topic, df))
    return out


def _graph_in_force(run: Run) -> tuple[list[pd.DataFrame], list[pd.DataFrame]]:
    """The last graph snapshot before a selection's start, moved to its first tick."""
    start = run.start
    topics = run.topics_with_schema("edlc.GraphSnapshot")
    if not start or not topics:
        return [], []
    selected = [df["tick"].min() for _, df in _frames(run, "edlc.GraphSnapshot", "nodes")]
    if selected and min(selected) <= start:
        return [], []
    before = read_run(run.path, topics=topics, end=start, warn=False)
    nodes = [before.frame(t, "nodes") for t in topics]
    nodes = [df for df in nodes if not df.empty]
    if not nodes:
        return [], []
    last = max(int(df["tick"].max()) for df in nodes)
    edges = [before.frame(t, "edges") for t in topics]
    return (
        [df[df["tick"] == last].assign(tick=start) for df in nodes],
        [df[df["tick"] == last].assign(tick=start) for df in edges],
    )


@dataclass
class LiveState:
    """What logging a run piece by piece (:class:`~edlc.replay.rerun.live.LiveView`) carries over.

    Attributes:
        log: The one logger of the stream (row counts, styles sent).
        nodes: Every graph snapshot's nodes seen so far (robot positions of later pieces).
        radius: The robots' radius (from the first snapshot's extent, as the export's).
        started: The static annotation context has been sent.
        tree: The design's layout and the swarms whose trees were sent (once, static).
    """

    log: _Logger
    nodes: pd.DataFrame | None = None
    radius: float = 1.0
    started: bool = False
    tree: tuple[TreeLayout, list[int]] | None = None


def _graph(
    log: _Logger, run: Run, carry: bool, live: LiveState | None = None
) -> tuple[pd.DataFrame | None, float]:
    """Log every graph snapshot; return the nodes table and a robot radius for the scale."""
    old_nodes, old_edges = _graph_in_force(run) if carry else ([], [])
    all_nodes = old_nodes + [df for _, df in _frames(run, "edlc.GraphSnapshot", "nodes")]
    if live is not None:  # a piece of a live run: the snapshots in force came with earlier pieces
        if all_nodes:
            new = pd.concat(all_nodes, ignore_index=True)
            if live.nodes is None:
                live.radius = float(max(np.ptp(new["x"]), np.ptp(new["y"]), 1.0)) / 120
            live.nodes = new if live.nodes is None else pd.concat([live.nodes, new])
            _log_graph(log, run, all_nodes, old_edges, live.radius)
        return live.nodes, live.radius
    if not all_nodes:
        return None, 1.0
    joined = pd.concat(all_nodes)
    extent = float(max(np.ptp(joined["x"]), np.ptp(joined["y"]), 1.0))
    return _log_graph(log, run, all_nodes, old_edges, extent / 120)


def _log_graph(
    log: _Logger,
    run: Run,
    all_nodes: list[pd.DataFrame],
    old_edges: list[pd.DataFrame],
    radius: float,
) -> tuple[pd.DataFrame, float]:
    """Log the graph snapshots ``all_nodes`` (with their edges); return the nodes and radius."""
    rr = log.rr
    nodes = pd.concat(all_nodes, ignore_index=True)
    edges = pd.concat(
        old_edges + [df for _, df in _frames(run, "edlc.GraphSnapshot", "edges")]
        or [pd.DataFrame(columns=["tick", "edge_src", "edge_dst"])],
        ignore_index=True,
    )
    ticks = np.unique(nodes["tick"].to_numpy())
    strips, lengths = [], []
    counts: dict[str, list[int]] = {"nodes": [], "home": [], "victims": []}
    pts: dict[str, list[np.ndarray]] = {"nodes": [], "home": [], "victims": []}
    labels: dict[str, list[str]] = {"home": [], "victims": []}
    for tick in ticks:
        nd = nodes[nodes["tick"] == tick].sort_values("node")
        xy = nd[["x", "y"]].to_numpy()
        ed = edges[edges["tick"] == tick]
        src, dst = ed["edge_src"].to_numpy(), ed["edge_dst"].to_numpy()
        ok = (src >= 0) & (src < len(xy)) & (dst >= 0) & (dst < len(xy))
        pairs = np.unique(np.sort(np.stack([src[ok], dst[ok]], axis=1), axis=1), axis=0)
        strips += [xy[[a, b]] for a, b in pairs]
        lengths.append(len(pairs))
        for name, mask in (
            ("nodes", np.ones(len(nd), bool)),
            ("home", nd["home"].to_numpy()),
            ("victims", nd["victim_site"].to_numpy()),
        ):
            pts[name].append(xy[mask])
            counts[name].append(int(mask.sum()))
        labels["home"] += ["home"] * int(nd["home"].sum())
        labels["victims"] += [f"victim site {n}" for n in nd["node"][nd["victim_site"]]]
    n = len(ticks)
    log.send(
        "world/graph/edges",
        ticks,
        [
            *rr.LineStrips2D.columns(strips=strips).partition(lengths),
            *rr.LineStrips2D.columns(
                radii=np.full(n, radius / 6, np.float32),
                colors=np.full((n, 3), 150, np.uint8),
                draw_order=np.full(n, 1.0, np.float32),
            ),
        ],
    )
    log.scalars("graph/edges", ticks, lengths)  # undirected edges per snapshot: damage over time
    style = {
        "nodes": ((110, 110, 110), radius / 2.5),
        "home": ((30, 170, 60), radius * 2.2),
        "victims": ((220, 40, 40), radius * 1.8),
    }
    for name in ("nodes", "home", "victims"):
        color, r = style[name]
        cols = [
            *rr.Points2D.columns(positions=np.concatenate(pts[name]).reshape(-1, 2)).partition(
                counts[name]
            )
        ]
        if name != "nodes":
            cols += [*rr.Points2D.columns(labels=labels[name]).partition(counts[name])]
        cols += [
            *rr.Points2D.columns(
                radii=np.full(n, r, np.float32),
                colors=np.tile(np.array(color, np.uint8), (n, 1)),
                draw_order=np.full(n, 2.0, np.float32),
            )
        ]
        log.send(f"world/graph/{name}", ticks, cols)
    return nodes, radius


def _node_positions(nodes: pd.DataFrame | None, ticks: np.ndarray, node: np.ndarray) -> np.ndarray:
    """Position of each (tick, node) in the graph snapshot in force at that tick."""
    out = np.full((len(ticks), 2), np.nan)
    if nodes is None:
        return out
    for tick in np.unique(nodes["tick"].to_numpy()):
        nd = nodes[nodes["tick"] == tick].sort_values("node")
        xy = nd[["x", "y"]].to_numpy()
        sel = (ticks >= tick) & (node >= 0) & (node < len(xy))
        out[sel] = xy[node[sel]]
    return out


def _robots(log: _Logger, run: Run, nodes: pd.DataFrame | None, radius: float) -> None:
    rr = log.rr
    states = {
        int(df["swarm"].iloc[0]) if df["swarm"].nunique() == 1 else -1: df
        for _, df in _frames(run, "edlc.SwarmState")
    }
    if -1 in states:  # several swarms on one topic: split by swarm
        mixed = states.pop(-1)
        states.update({int(s): g for s, g in mixed.groupby("swarm")})
    swarms = set(states)
    poses = {}
    for topic, df in _frames(run, "foxglove.PointCloud"):
        m = re.fullmatch(r"/swarm(?:/(\d+))?/poses", topic)
        if m is not None and topic == S.poses_topic(int(m.group(1) or 0)):
            poses[int(m.group(1) or 0)] = df
            swarms.add(int(m.group(1) or 0))
    for swarm in sorted(swarms):
        state = states.get(swarm)
        if swarm in poses:
            df = poses[swarm][["tick", "robot", "x", "y"]]
            if state is not None:
                df = df.merge(
                    state[["tick", "robot", "teacher", "carrying"]],
                    on=["tick", "robot"],
                    how="left",
                )
        else:
            df = state.copy()  # type: ignore[union-attr]
            if "x" not in df or df["x"].isna().all():
                xy = _node_positions(nodes, df["tick"].to_numpy(), df["node"].to_numpy())
                df["x"], df["y"] = xy[:, 0], xy[:, 1]
        df = df.sort_values(["tick", "robot"], kind="stable")
        teacher = df["teacher"].fillna(-1).to_numpy() if "teacher" in df else np.full(len(df), -1)
        carrying = (
            df["carrying"].to_numpy(dtype=bool, na_value=False)
            if "carrying" in df
            else np.zeros(len(df), bool)
        )
        ticks, counts = np.unique(df["tick"].to_numpy(), return_counts=True)
        log.send(
            f"world/swarm{swarm}/robots",
            ticks,
            [
                *rr.Points2D.columns(
                    positions=df[["x", "y"]].to_numpy(np.float64),
                    class_ids=(teacher.astype(np.int64) + 1).astype(np.uint16),
                    radii=np.where(carrying, 2.0 * radius, radius).astype(np.float32),
                ).partition(counts),
                *rr.Points2D.columns(
                    draw_order=np.full(len(ticks), 5.0, np.float32),
                    show_labels=np.zeros(len(ticks), bool),
                ),
            ],
        )
        if state is None:
            continue
        g = state.groupby("tick")
        ticks = np.asarray(list(g.groups))
        act = (
            state.groupby(["tick", "activity"])
            .size()
            .unstack(fill_value=0)
            .reindex(index=ticks, columns=range(len(ACTIVITY_NAMES)), fill_value=0)
        )
        for code, name in enumerate(ACTIVITY_NAMES):
            log.scalars(f"swarm{swarm}/activity/{name}", ticks, act[code].to_numpy())
            log.style(f"swarm{swarm}/activity/{name}", _ACTIVITY_COLORS[code], name)
        log.scalars(f"swarm{swarm}/carrying", ticks, g["carrying"].sum().to_numpy())
        reward = g["reward"].sum().to_numpy()
        log.scalars(f"swarm{swarm}/reward/tick", ticks, reward)
        # the running total goes on from the last piece of a live run (summed in the same order)
        total = np.cumsum(np.concatenate([[log.totals.get(swarm, 0.0)], reward]))[1:]
        if len(total):
            log.totals[swarm] = float(total[-1])
        log.scalars(f"swarm{swarm}/reward/cumulative", ticks, total)


def _episodes(log: _Logger, run: Run, names: list[str]) -> None:
    for _, df in _frames(run, "edlc.EpisodeSummary"):
        swarms_of = df.groupby("teacher")["swarm"].nunique()
        for (swarm, teacher), g in df.groupby(["swarm", "teacher"], sort=True):
            shared = swarms_of[teacher] > 1  # the same teacher name in several swarms
            name = f"swarm{swarm}-{teacher}" if shared else str(teacher)
            g = g.sort_values("tick", kind="stable")
            index = names.index(teacher) if teacher in names else len(names) + int(swarm)
            for fld in ("reward", "epsilon", "model_error", "deliveries"):
                log.scalars(f"episodes/{fld}/{name}", g["tick"].to_numpy(), g[fld].to_numpy())
                log.style(f"episodes/{fld}/{name}", _PALETTE[index % len(_PALETTE)], name)


def _messages(log: _Logger, run: Run) -> None:
    for _, df in _frames(run, "edlc.TeacherMessages"):
        texts = [
            f"{k} {s} -> {r}: entries {e}, corrupted {c}, dropped {d}, samples {n}"
            + (
                f", expected reward {x:.6g}, epsilon {eps:.3g}, {'accepted' if a else 'rejected'}"
                if k == "plan"
                else ""
            )
            for k, s, r, e, c, d, n, x, eps, a in zip(
                df["kind"],
                df["sender"],
                df["receiver"],
                df["entries"],
                df["corrupted"],
                df["dropped"],
                df["samples"],
                df["expected_reward"],
                df["epsilon"],
                df["accepted"],
                strict=True,
            )
        ]
        bad = (df["corrupted"].to_numpy() > 0) | (df["dropped"].to_numpy() > 0)
        log.text(
            "messages/log", df["tick"].to_numpy(), texts, ["WARN" if b else "INFO" for b in bad]
        )
        counts = df.groupby(["tick", "kind"], observed=False).size().unstack(fill_value=0)
        for kind in counts.columns:
            log.scalars(f"messages/count/{kind}", counts.index.to_numpy(), counts[kind].to_numpy())


def _texts(log: _Logger, run: Run) -> None:
    for _, df in _frames(run, "edlc.WorldEvent"):
        log.text("events", df["tick"].to_numpy(), [str(t) for t in df["text"]], ["WARN"] * len(df))
    for _, df in _frames(run, "foxglove.Log"):
        texts = [
            f"[{n}] {m}" if n else str(m) for n, m in zip(df["name"], df["message"], strict=True)
        ]
        log.text(
            "log",
            df["tick"].to_numpy(),
            texts,
            [_LEVELS.get(str(lv), "INFO") for lv in df["level"]],
        )


def _trace(log: _Logger, run: Run) -> None:
    for _, df in _frames(run, "edlc.XbtTrace"):
        for key, table in (("visits", "node"), ("status", "status")):
            counts = df.groupby(["tick", table], observed=False).size().unstack(fill_value=0)
            for name in counts.columns:
                path = str(name).strip("/") or "root"
                log.scalars(f"xbt/{key}/{path}", counts.index.to_numpy(), counts[name].to_numpy())


def _swarms(run: Run, trace: pd.DataFrame | None) -> list[int]:
    """The swarms of a run: those traced, else those of ``/swarm/state``, else swarm 0."""
    if trace is not None:
        return sorted(int(s) for s in trace["swarm"].unique())
    found = {int(s) for _, df in _frames(run, "edlc.SwarmState") for s in df["swarm"].unique()}
    return sorted(found) or [0]


def _tree(log: _Logger, run: Run, robot: int | None, live: LiveState | None) -> None:
    """``xbt/tree/swarm<k>``: the design drawn as a graph, coloured per traced tick."""
    rr, rec = log.rr, log.rec
    trace = trace_frame(run)
    if live is not None and live.tree is not None:
        layout, swarms = live.tree
    else:
        found = design_layout(run, trace_ids(trace))
        if found is None:
            return
        layout, swarms = found, _swarms(run, trace)
        # a live run's first piece tells from the config whether traces will follow
        traced = trace is not None or (live is not None and bool(run.config.get("trace_xbt")))
        n = len(layout.ids)
        for k, swarm in enumerate(swarms):
            entity = f"{TREE_ENTITY}/swarm{swarm}"
            shift = np.array([0.0, k * (layout.height + 3 * DY)])  # the next swarm's below
            # traced: the labels and colours are logged per tick (a static one would hide them);
            # untraced: static labels, no colours
            labels = None if traced else _swarm_labels(layout.labels, swarm, len(swarms))
            nodes = rr.GraphNodes(
                node_ids=layout.ids,
                positions=layout.positions + shift,
                labels=labels,
                show_labels=True,
            )
            rec.log(entity, nodes, static=True)
            rec.log(entity, rr.GraphEdges(layout.edges, graph_type="directed"), static=True)
        if live is not None:
            live.tree = (layout, swarms)
    if trace is None:
        return
    n = len(layout.ids)
    for swarm in swarms:
        ticks = tree_ticks(trace, layout, swarm, robot)
        if not len(ticks.ticks):
            continue
        labels = []
        for t in range(len(ticks.ticks)):
            labels += _swarm_labels(ticks.labels[t * n : (t + 1) * n], swarm, len(swarms))
        log.send(
            f"{TREE_ENTITY}/swarm{swarm}",
            ticks.ticks,
            [
                *rr.GraphNodes.columns(colors=ticks.colors.reshape(-1, 3), labels=labels).partition(
                    np.full(len(ticks.ticks), n)
                )
            ],
        )


def _swarm_labels(labels: list[str], swarm: int, swarms: int) -> list[str]:
    """The labels of one tree; with several swarms, the root's names its swarm."""
    if swarms < 2 or not labels:
        return list(labels)
    return [f"swarm {swarm}: {labels[0]}", *labels[1:]]


def log_run(
    run: Run,
    rec: Any,
    *,
    carry_graph: bool = True,
    live: LiveState | None = None,
    robot: int | None = None,
) -> dict[str, int]:
    """Log a run (or a selection of it) to a Rerun recording stream, column-wise.

    Args:
        run: The run (e.g. ``read_run(...)`` or ``open_playback(...).run``).
        rec: A :class:`rerun.RecordingStream` with its sink already set.
        carry_graph: For a selection that starts after the last graph snapshot before it, also
            log that snapshot (read from the file) at the selection's first tick, so the world
            is drawn from the start.
        live: For a run logged piece by piece while it runs: the state carried between pieces
            (the pieces together log what one call on the whole run logs).
        robot: Colour the design's tree by this robot's path (of each swarm) instead of the
            shares of all robots (see :mod:`edlc.replay.rerun.tree`).

    Returns:
        Entity path -> rows logged (so far, for a live run).
    """
    import rerun as rr

    log = live.log if live is not None else _Logger(rec, run.dt_ns)
    names = teacher_names(run)
    n = max(
        len(names),
        1 + max([int(df["teacher"].max()) for _, df in _frames(run, "edlc.SwarmState")] or [-1]),
    )
    infos = [rr.AnnotationInfo(id=0, label="no teacher", color=(160, 160, 160))]
    infos += [
        rr.AnnotationInfo(
            id=i + 1,
            label=names[i] if i < len(names) else f"teacher {i}",
            color=_PALETTE[i % len(_PALETTE)],
        )
        for i in range(n)
    ]
    if live is None or not live.started:
        rec.log("world", rr.AnnotationContext(infos), static=True)
        if live is not None:
            live.started = True
    _tree(log, run, robot, live)  # first: a live run sends its static tree with the first piece
    nodes, radius = _graph(log, run, carry_graph and live is None, live)
    _robots(log, run, nodes, radius)
    _episodes(log, run, names)
    _messages(log, run)
    _texts(log, run)
    _trace(log, run)
    return log.rows
