"""The typed per-topic write methods of :class:`edlc.record.Recorder`: world, swarm, log.

The teacher and XBT topics are in :mod:`edlc.record._topics_learning`.

Each method writes one message; arrays are numpy arrays (or sequences) over robots, edges, events
or visits, and all arrays of one call must have the same length. ``topic`` overrides the default
topic (e.g. one state topic per swarm); the reader recognises messages by schema, not by topic.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from edlc.record import schemas as S
from edlc.record._foxglove import (
    POINT_DTYPE,
    _template,
    encode_log,
    encode_point_cloud,
    timestamp_bytes,
)
from edlc.record._wire import MessageEncoder
from edlc.record.errors import InvalidRecordError

__all__ = ["Entry", "TopicWriters", "WriterBase"]

Entry = tuple[str, Any, int, Any, "int | None"]
"""A message to write: ``(topic, message class, tick, payload bytes, episode or None)``, what
:meth:`Recorder._emit` takes (:meth:`Recorder.emit_batch` writes many)."""

_STATE_TAGS = np.array([0x08, 0x10, 0x18], np.uint8)  # tick, episode, swarm (varints)
_STATE_FIELDS = np.array([0x22, 0x2A, 0x32, 0x3A, 0x42, 0x4A], np.uint8)  # node .. activity
_REWARD_FIELDS = np.array([0x22, 0x2A, 0x32], np.uint8)  # robot, kind, value
_POSE_FIELDS = np.array([0, 0x32], np.uint8)  # timestamp + the template (as is), the points
_NO_SCALARS = np.zeros(0, np.uint8)

_ENC = {cls: MessageEncoder(cls.DESCRIPTOR) for cls in (*S.OWN_SCHEMAS.values(), S.TeacherMessage)}
_STATE = _ENC[S.SwarmState].positional(
    "tick", "episode", "swarm", "node", "target", "carrying", "teacher", "reward", "activity",
    "x", "y", "heading",
)  # fmt: skip
_REWARDS = _ENC[S.RewardEvents].positional("tick", "episode", "swarm", "robot", "kind", "value")
_LEVELS = {level.name.lower(): int(level) for level in S.LogLevel}
_LEVELS["warn"] = int(S.LogLevel.WARNING)


def _same_length(names: Sequence[str], arrays: Sequence[Any]) -> int:
    """The length of the first array; raises unless every other (not ``None``) has it too."""
    n = len(arrays[0])
    for arr in arrays:
        if arr is not None and len(arr) != n:
            name = names[[a is arr for a in arrays].index(True)]
            raise InvalidRecordError(f"{name} has {len(arr)} elements, {names[0]} has {n}")
    return n


def _codes(values: Any, enum: type[Any], what: str) -> np.ndarray:
    """Enum codes from ints, IntEnum members or (case-insensitive) names."""
    if isinstance(values, np.ndarray) and values.dtype.kind in "iub":
        return values
    try:
        return np.array(
            [int(v) if isinstance(v, int | np.integer) else enum[str(v).upper()] for v in values],
            dtype=np.int64,
        )
    except KeyError as exc:
        names = ", ".join(m.name.lower() for m in enum)
        bad = str(exc.args[0]).lower()
        raise InvalidRecordError(f"unknown {what} {bad!r} (known: {names})") from None


def _encode(
    scalars: np.ndarray,
    scalar_tags: np.ndarray,
    tags: np.ndarray,
    fields: list[np.ndarray],
    offsets: np.ndarray,
    messages: int,
) -> list[memoryview]:
    """The payloads of ``messages`` messages (:func:`~edlc.record._bulk_write.encode_payloads`)."""
    from edlc.record._bulk_write import encode_payloads, payload_bound

    out = np.empty(payload_bound(messages, scalars.shape[1], fields), np.uint8)
    ends = np.empty(messages, np.int64)
    flat = tuple(f if f.flags.writeable else f.copy() for f in fields)  # (one array type)
    encode_payloads(scalars, scalar_tags, tags, flat, offsets, out, ends)
    view = memoryview(out.data)
    starts = [0, *ends[:-1].tolist()]
    return [view[a:b] for a, b in zip(starts, ends.tolist(), strict=True)]


class WriterBase:
    """What the write mixins need from :class:`Recorder`."""

    dt_ns: int
    _trace_tables: dict[tuple[str, ...], bytes]
    _string_tables: dict[tuple[str, ...], tuple[Any, Any, int]]

    def _emit(
        self, topic: str, message_class: Any, tick: int, data: bytes, episode: int | None = None
    ) -> None:  # pragma: no cover - implemented by Recorder
        raise NotImplementedError


class TopicWriters(WriterBase):
    """Typed write methods of the world, swarm and log topics (mixed into :class:`Recorder`)."""

    def graph(
        self,
        tick: int,
        *,
        episode: int,
        reason: str,
        node_x: Any,
        node_y: Any,
        edge_src: Any,
        edge_dst: Any,
        edge_cost: Any,
        home: int = 0,
        victim_sites: Any = (),
        topic: str = S.GRAPH_TOPIC,
    ) -> None:
        """Record the full graph (``edlc.GraphSnapshot`` on ``/world/graph``).

        Args:
            tick: Tick of the snapshot.
            episode: Episode of the snapshot.
            reason: Why it was taken: ``"initial"``, ``"damage"``, ...
            node_x: Node x coordinates (by node id).
            node_y: Node y coordinates.
            edge_src: Source node of every directed edge.
            edge_dst: Destination node of every edge.
            edge_cost: Cost of every edge.
            home: Node id of home.
            victim_sites: Node ids of the victim sites.
            topic: Topic to write to.
        """
        _same_length(("node_x", "node_y"), (node_x, node_y))
        _same_length(("edge_src", "edge_dst", "edge_cost"), (edge_src, edge_dst, edge_cost))
        data = _ENC[S.GraphSnapshot].encode(
            {
                "tick": tick,
                "episode": episode,
                "reason": reason,
                "node_x": node_x,
                "node_y": node_y,
                "edge_src": edge_src,
                "edge_dst": edge_dst,
                "edge_cost": edge_cost,
                "home": home,
                "victim_sites": victim_sites,
            }
        )
        self._emit(topic, S.GraphSnapshot, tick, data, episode)

    def world_event(
        self,
        tick: int,
        *,
        episode: int,
        kind: str,
        edges_removed: int = 0,
        edges_added: int = 0,
        cost_noise: float = 0.0,
        text: str = "",
        topic: str = S.EVENTS_TOPIC,
        log: bool = True,
    ) -> None:
        """Record a change of the world (``edlc.WorldEvent``), mirrored as a ``foxglove.Log``.

        Args:
            tick: Tick of the event.
            episode: Episode of the event.
            kind: ``"catastrophic"``, ``"gradual"``, ...
            edges_removed: Edges deleted.
            edges_added: Edges added.
            cost_noise: Standard deviation of the cost noise.
            text: Description; default: made from the numbers.
            topic: Topic to write to.
            log: Also write a WARNING ``foxglove.Log`` named ``world`` on ``/log``.
        """
        if not text:
            text = (
                f"{kind} damage: -{edges_removed} +{edges_added} edges, cost noise {cost_noise:g}"
            )
        data = _ENC[S.WorldEvent].encode(
            {
                "tick": tick,
                "episode": episode,
                "kind": kind,
                "edges_removed": edges_removed,
                "edges_added": edges_added,
                "cost_noise": cost_noise,
                "text": text,
            }
        )
        self._emit(topic, S.WorldEvent, tick, data, episode)
        if log:
            self.log(tick, text, level="warning", name="world")

    def swarm_state(
        self,
        tick: int,
        *,
        episode: int,
        node: Any,
        target: Any,
        carrying: Any,
        teacher: Any,
        reward: Any,
        activity: Any,
        swarm: int = 0,
        x: Any = None,
        y: Any = None,
        heading: Any = None,
        topic: str = S.STATE_TOPIC,
    ) -> None:
        """Record the state of every robot of a swarm at one tick (``edlc.SwarmState``).

        Args:
            tick: The tick.
            episode: The episode.
            node: Node id per robot (int32).
            target: Node id of each robot's target.
            carrying: Whether each robot carries a victim (bool).
            teacher: Index of the teacher whose plan each robot uses, -1 none.
            reward: Reward each robot obtained this tick (float64).
            activity: Code of the root branch that ran for each robot.
            swarm: Index of the swarm.
            x: Optional x position per robot (continuous worlds).
            y: Optional y position.
            heading: Optional heading.
            topic: Topic to write to.
        """
        _same_length(
            ("node", "target", "carrying", "teacher", "reward", "activity", "x", "y", "heading"),
            (node, target, carrying, teacher, reward, activity, x, y, heading),
        )
        data = _STATE(
            tick, episode, swarm, node, target, carrying, teacher, reward, activity, x, y, heading
        )
        self._emit(topic, S.SwarmState, tick, data, episode)

    def poses(
        self,
        tick: int,
        x: Any,
        y: Any,
        *,
        swarm: int = 0,
        z: Any = None,
        frame_id: str = "world",
        topic: str | None = None,
    ) -> None:
        """Record robot positions as a ``foxglove.PointCloud`` (x, y, z float32; point r = robot r).

        Args:
            tick: The tick.
            x: x per robot.
            y: y per robot.
            swarm: Index of the swarm (selects the default topic, see :func:`poses_topic`).
            z: Optional z per robot (default 0).
            frame_id: Coordinate frame of the points.
            topic: Topic to write to; default ``poses_topic(swarm)``.
        """
        _same_length(("x", "y", "z"), (x, y, z))
        data = encode_point_cloud(int(tick) * self.dt_ns, x, y, z, frame_id)
        self._emit(topic or S.poses_topic(swarm), S.PointCloud, tick, data)

    def tick_batch(  # noqa: D417 (the per-robot arrays described in groups)
        self,
        ticks: np.ndarray,
        *,
        episode: int,
        swarm: int,
        node: np.ndarray,
        target: np.ndarray,
        carrying: np.ndarray,
        teacher: np.ndarray,
        reward: np.ndarray,
        activity: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        events: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        poses_every: int = 1,
        state_every: int = 1,
    ) -> list[list[Entry]]:
        """Encode, not write, the state, poses and reward events of a swarm over ``W`` ticks.

        The messages of :meth:`swarm_state` (no positions: a graph world), :meth:`poses` and
        :meth:`rewards` of each tick, their payloads encoded in one compiled call per topic, for
        :meth:`~edlc.record.Recorder.emit_batch` (the same bytes as those methods).

        Args:
            ticks: int64 ``(W,)`` the ticks.
            episode: Their episode.
            swarm: The swarm's index.
            node, target, carrying, teacher, reward, activity: ``(W, N)`` per tick and robot (as
                :meth:`swarm_state` takes them).
            x, y: ``(W, N)`` the robots' positions (the poses).
            events: ``(start, robot, kind, value)``: tick ``k``'s reward events are
                ``start[k] .. start[k + 1] - 1`` of the other three.
            poses_every: Poses only at the ticks that are multiples of this.
            state_every: The state only at the ticks that are multiples of this.

        Returns:
            Per tick, its messages in the order the per-tick methods write them.
        """
        w, n = node.shape
        ticks = np.asarray(ticks, np.int64)
        stated = np.flatnonzero(ticks % state_every == 0)
        q = stated.size
        every = q == w
        state_fields = [
            np.ascontiguousarray(f if every else f[stated], dtype)
            for f, dtype in ((node, "<i4"), (target, "<i4"), (carrying, np.bool_),
                             (teacher, "<i4"), (reward, "<f8"), (activity, "<i4"))
        ]  # fmt: skip
        states: list[Any] = []
        if q:
            flats = [f.reshape(-1).view(np.uint8) for f in state_fields]
            offsets = np.stack([np.arange(q + 1, dtype=np.int64) * (f.size // q) for f in flats])
            scalars = np.stack([ticks[stated], np.full(q, episode), np.full(q, swarm)], axis=1)
            states = _encode(scalars, _STATE_TAGS, _STATE_FIELDS, flats, offsets, q)
        state_of = dict(zip(stated.tolist(), range(q), strict=True))
        # poses: timestamp and template as is, then the float32 points (z = 0)
        posed = np.flatnonzero(ticks % poses_every == 0)
        p = posed.size
        points = np.zeros((p, n, 3), POINT_DTYPE)
        points[:, :, 0] = x[posed]
        points[:, :, 1] = y[posed]
        heads = [timestamp_bytes(int(t) * self.dt_ns) + _template("world")
                 for t in ticks[posed].tolist()]  # fmt: skip
        head_offsets = np.zeros(p + 1, np.int64)
        np.cumsum([len(h) for h in heads], out=head_offsets[1:])
        flats = [np.frombuffer(b"".join(heads), np.uint8), points.reshape(-1).view(np.uint8)]
        offsets = np.stack([head_offsets, np.arange(p + 1, dtype=np.int64) * (n * 12)])
        poses = (
            _encode(np.zeros((p, 0), np.int64), _NO_SCALARS, _POSE_FIELDS, flats, offsets, p)
            if p
            else []
        )
        pose_of = dict(zip(posed.tolist(), range(p), strict=True))
        # reward events: the ticks that have some
        start, robot, kind, value = events
        has = np.flatnonzero(np.diff(start) > 0)
        rewards: list[Any] = []
        if has.size:
            lo, hi = start[has], start[has + 1]
            taken = np.concatenate([np.arange(a, b) for a, b in zip(lo.tolist(), hi.tolist(),
                                                                    strict=True)])  # fmt: skip
            counts = np.concatenate([[0], np.cumsum(hi - lo)])
            flats = [
                np.ascontiguousarray(robot[taken], "<i4").view(np.uint8),
                np.ascontiguousarray(kind[taken], np.uint8),
                np.ascontiguousarray(value[taken], "<f8").view(np.uint8),
            ]
            offsets = np.stack([counts * 4, counts, counts * 8]).astype(np.int64)
            m = has.size
            scalars = np.stack([ticks[has], np.full(m, episode), np.full(m, swarm)], axis=1)
            rewards = _encode(scalars, _STATE_TAGS, _REWARD_FIELDS, flats, offsets, m)
        poses_topic = S.poses_topic(swarm)
        out: list[list[Entry]] = []
        for k, tick in enumerate(ticks.tolist()):
            row: list[Entry] = []
            if k in state_of:
                row.append((S.STATE_TOPIC, S.SwarmState, tick, states[state_of[k]], episode))
            if k in pose_of:
                row.append((poses_topic, S.PointCloud, tick, poses[pose_of[k]], None))
            out.append(row)
        for j, k in enumerate(has.tolist()):
            out[k].append((S.REWARDS_TOPIC, S.RewardEvents, int(ticks[k]), rewards[j], episode))
        return out

    def rewards(
        self,
        tick: int,
        *,
        episode: int,
        robot: Any,
        kind: Any,
        value: Any,
        swarm: int = 0,
        topic: str = S.REWARDS_TOPIC,
    ) -> bool:
        """Record the reward events of one tick (``edlc.RewardEvents``); nothing when empty.

        Args:
            tick: The tick.
            episode: The episode.
            robot: Robot index per event.
            kind: :class:`RewardKind` code (or name: ``"move"``, ``"pickup"``, ...) per event.
            value: Reward value per event.
            swarm: Index of the swarm.
            topic: Topic to write to.

        Returns:
            Whether a message was written.
        """
        if _same_length(("robot", "kind", "value"), (robot, kind, value)) == 0:
            return False
        codes = _codes(kind, S.RewardKind, "reward kind")
        data = _REWARDS(tick, episode, swarm, robot, codes, value)
        self._emit(topic, S.RewardEvents, tick, data, episode)
        return True

    def log(
        self,
        tick: int,
        text: str,
        *,
        level: str | int = "info",
        name: str = "edlc",
        topic: str = S.LOG_TOPIC,
    ) -> None:
        """Record a log line as a ``foxglove.Log`` (shown by Foxglove's Log panel, Rerun's TextLog).

        Args:
            tick: The tick.
            text: The message.
            level: ``"debug"``, ``"info"``, ``"warning"``, ``"error"``, ``"fatal"`` or a code.
            name: Logger name.
            topic: Topic to write to.
        """
        if isinstance(level, str):
            if level.lower() not in _LEVELS:
                raise InvalidRecordError(f"unknown log level {level!r} (known: {sorted(_LEVELS)})")
            code = _LEVELS[level.lower()]
        else:
            code = int(level)
        self._emit(topic, S.Log, tick, encode_log(int(tick) * self.dt_ns, code, text, name))

    def write(self, topic: str, message: Any, tick: int, *, episode: int | None = None) -> None:
        """Record any protobuf message (its schema is registered from its class on first use).

        Args:
            topic: Topic to write to.
            message: A protobuf message instance.
            tick: The tick.
            episode: The episode (used only for the flush-on-new-episode policy).
        """
        data = message.SerializeToString(deterministic=True)
        self._emit(topic, type(message), tick, data, episode)
