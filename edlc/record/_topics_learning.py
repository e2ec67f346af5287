"""The typed write methods of :class:`edlc.record.Recorder` for teachers and XBT traces.

Topics ``/messages`` (edlc.TeacherMessages), ``/episodes`` (edlc.EpisodeSummary),
``/teachers/<name>/model`` (edlc.TeacherModel) and ``/xbt/trace`` (edlc.XbtTrace).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from edlc.record import schemas as S
from edlc.record._teacher_message import _string, encode_teacher_message
from edlc.record._topics import _ENC, _STATE_TAGS, Entry, WriterBase, _codes, _encode, _same_length
from edlc.record._wire import length_delimited
from edlc.record.errors import InvalidRecordError

__all__ = ["LearningWriters"]

_TRACE = _ENC[S.XbtTrace]
_MESSAGES = _ENC[S.TeacherMessages].positional("tick", "episode", "swarm", "messages")
_SAMPLES = _ENC[S.SampleBatch].positional(
    "tick", "episode", "swarm", "teacher", "robot", "sample_tick", "src", "dst", "cost", "failed"
)
_MESSAGE_COLUMNS = (
    "kind", "sender", "receiver", "entries", "corrupted", "dropped", "expected_reward", "epsilon",
    "samples", "accepted", "node",
)  # fmt: skip


_SAMPLE_FIELDS = np.array([0, 0x2A, 0x32, 0x3A, 0x42, 0x4A, 0x52], np.uint8)
"""The teacher (its whole field, as is), then robot, sample_tick, src, dst, cost, failed."""
_STRING_FIELDS = ("sender", "receiver", "node")


def _string_table(strings: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, int]:
    """Every string's whole encoded field as sender, receiver and node (ids ``f * S + s``)."""
    fields = [_string(name, value) if value else b"" for name in _STRING_FIELDS
              for value in strings]  # fmt: skip
    offsets = np.zeros(len(fields) + 1, np.int64)
    np.cumsum([len(f) for f in fields], out=offsets[1:])
    text = np.frombuffer(b"".join(fields) or b"\0", np.uint8).copy()
    return text, offsets, max((len(f) for f in fields), default=0)


def _python(column: Any) -> list[Any]:
    """A column as Python numbers (a list as it is: the field encoders call ``int``/``float``)."""
    return column if type(column) is list else np.asarray(column).tolist()


_SAMPLE_TEACHER: dict[str, bytes] = {}


def _teacher_field(name: str) -> bytes:
    """The whole ``teacher`` field (4) of a sample batch."""
    raw = name.encode()
    return length_delimited(b"\x22", raw) if raw else b""


class LearningWriters(WriterBase):
    """Typed write methods of the teacher and XBT topics (mixed into :class:`Recorder`)."""

    def messages(
        self,
        tick: int,
        *,
        episode: int,
        kind: Any,
        sender: Sequence[str],
        receiver: Sequence[str],
        entries: Any,
        corrupted: Any,
        dropped: Any,
        expected_reward: Any,
        epsilon: Any,
        samples: Any,
        accepted: Any,
        node: Sequence[str] | None = None,
        swarm: int = 0,
        topic: str = S.MESSAGES_TOPIC,
    ) -> bool:
        """Record the teacher/student messages of one tick (``edlc.TeacherMessages``).

        All arguments but ``tick``, ``episode``, ``swarm`` and ``topic`` are columns with one
        element per message; nothing is written when there are none.

        Args:
            tick: The tick.
            episode: The episode.
            kind: :class:`MessageKind` code or name (``"plan_request"``, ``"plan"``, ``"report"``).
            sender: Sender address, e.g. ``"robot/7"`` or ``"teacher/dp"``.
            receiver: Receiver address.
            entries: Table entries sent.
            corrupted: Entries corrupted by the channel.
            dropped: Entries dropped by the bandwidth limit.
            expected_reward: The teacher's expected reward.
            epsilon: The teacher's epsilon.
            samples: Samples handed in.
            accepted: Whether the student accepted the plan.
            node: XBT node id the decisions of a plan are for ("" for other messages).
            swarm: Index of the swarm.
            topic: Topic to write to.

        Returns:
            Whether a message was written.
        """
        nodes = [""] * len(sender) if node is None else node
        numbers = (entries, corrupted, dropped, expected_reward, epsilon, samples)
        columns = (kind, sender, receiver, *numbers, accepted, nodes)
        if _same_length(_MESSAGE_COLUMNS, columns) == 0:
            return False
        codes = _codes(kind, S.MessageKind, "message kind").tolist()
        rows = zip(
            codes,
            sender,
            receiver,
            *(_python(c) for c in numbers),
            _python(accepted),
            nodes,
            strict=True,
        )
        items = [encode_teacher_message(*row) for row in rows]
        self._emit(topic, S.TeacherMessages, tick, _MESSAGES(tick, episode, swarm, items), episode)
        return True

    def episode_summary(
        self,
        tick: int,
        *,
        episode: int,
        teacher: str,
        reward: float,
        epsilon: float = 0.0,
        model_error: float = 0.0,
        samples: int = 0,
        failures: int = 0,
        robots: int = 0,
        deliveries: int = 0,
        trust: float = 0.0,
        plans_offered: int = 0,
        plans_accepted: int = 0,
        swarm: int = 0,
        topic: str = S.EPISODES_TOPIC,
    ) -> None:
        """Record the summary of an episode (``edlc.EpisodeSummary``), at the episode's last tick.

        Args:
            tick: Tick of the episode end.
            episode: The episode.
            teacher: Teacher name.
            reward: Total reward of all robots of the swarm in the episode.
            epsilon: The teacher's epsilon.
            model_error: The teacher's model error.
            samples: Samples the teacher received.
            failures: Failed moves reported.
            robots: Robots in the swarm.
            deliveries: Victims delivered home.
            trust: Mean trust of the swarm's students in this teacher.
            plans_offered: Plans the teacher offered in the episode.
            plans_accepted: Plans students accepted.
            swarm: Index of the swarm.
            topic: Topic to write to.
        """
        data = _ENC[S.EpisodeSummary].encode(
            {
                "episode": episode,
                "tick": tick,
                "swarm": swarm,
                "teacher": teacher,
                "reward": reward,
                "epsilon": epsilon,
                "model_error": model_error,
                "samples": samples,
                "failures": failures,
                "robots": robots,
                "deliveries": deliveries,
                "trust": trust,
                "plans_offered": plans_offered,
                "plans_accepted": plans_accepted,
            }
        )
        self._emit(topic, S.EpisodeSummary, tick, data, episode)

    def messages_batch(
        self,
        ticks: np.ndarray,
        *,
        episode: int,
        swarm: int,
        start: np.ndarray,
        columns: tuple[np.ndarray, ...],
        strings: tuple[str, ...],
    ) -> list[Entry | None]:
        """Encode, not write, the ``/messages`` of a swarm over ``W`` ticks (as :meth:`messages`).

        Args:
            ticks: int64 ``(W,)`` the ticks.
            episode: Their episode.
            swarm: The swarm's index.
            start: ``(W + 1,)``: tick ``k``'s messages are rows ``start[k] .. start[k + 1] - 1``.
            columns: ``(kind, sender, receiver, entries, corrupted, dropped, expected_reward,
                epsilon, samples, accepted, node)``, one row per message; ``sender``,
                ``receiver`` and ``node`` as indices into ``strings``.
            strings: The addresses and node ids.

        Returns:
            Per tick its message (for :meth:`~edlc.record.Recorder.emit_batch`), or ``None``.
        """
        from edlc.record._bulk_write import encode_teacher_messages, teacher_messages_bound

        table = self._string_tables.get(strings)
        if table is None:
            table = self._string_tables[strings] = _string_table(strings)
        text, offsets, longest = table
        if longest > 160:  # pragma: no cover - addresses and node ids are short
            raise InvalidRecordError(f"a message string of {longest} bytes is too long")
        (kind, sender, receiver, entries, corrupted, dropped, expected, epsilon, samples,
         accepted, node) = columns  # fmt: skip
        start = np.asarray(start, np.int64)
        has = np.flatnonzero(np.diff(start) > 0)
        out: list[Entry | None] = [None] * len(ticks)
        if not has.size:
            return out
        lo, hi = int(start[0]), int(start[-1])
        n = len(strings)
        items = np.stack([
            kind[lo:hi], sender[lo:hi], n + receiver[lo:hi], entries[lo:hi], corrupted[lo:hi],
            dropped[lo:hi], samples[lo:hi], accepted[lo:hi], 2 * n + node[lo:hi],
        ], axis=1).astype(np.int64)  # fmt: skip
        doubles = np.empty((hi - lo, 2), "<f8")
        doubles[:, 0] = expected[lo:hi]
        doubles[:, 1] = epsilon[lo:hi]
        ticks = np.asarray(ticks, np.int64)
        m = has.size
        heads = np.stack(
            [ticks[has], np.full(m, episode), np.full(m, swarm), start[has] - lo,
             start[has + 1] - lo], axis=1,
        ).astype(np.int64)  # fmt: skip
        buf = np.empty(teacher_messages_bound(m, hi - lo, longest), np.uint8)
        ends = np.empty(m, np.int64)
        encode_teacher_messages(heads, items, (text, offsets), doubles.view(np.uint8), buf, ends)
        view = memoryview(buf.data)
        first = [0, *ends[:-1].tolist()]
        for j, k in enumerate(has.tolist()):
            out[k] = (S.MESSAGES_TOPIC, S.TeacherMessages, int(ticks[k]),
                      view[first[j] : int(ends[j])], episode)  # fmt: skip
        return out

    def samples_batch(
        self,
        ticks: np.ndarray,
        *,
        episode: int,
        swarm: int,
        batches: list[tuple[int, str, np.ndarray]],
        columns: tuple[np.ndarray, ...],
    ) -> list[Entry]:
        """Encode, not write, sample batches (as :meth:`samples`), in the order given.

        Args:
            ticks: The ticks (indexed by the batches' ``k``).
            episode: Their episode.
            swarm: The swarm's index.
            batches: ``(k, teacher, rows)`` per message: its tick ``ticks[k]``, its receiving
                teacher, and its rows of ``columns`` (not empty).
            columns: ``(robot, sample_tick, src, dst, cost, failed)``.

        Returns:
            The messages (for :meth:`~edlc.record.Recorder.emit_batch`).
        """
        if not batches:
            return []
        rows = np.concatenate([r for _, _, r in batches])
        counts = np.zeros(len(batches) + 1, np.int64)
        np.cumsum([len(r) for _, _, r in batches], out=counts[1:])
        robot, sample_tick, src, dst, cost, failed = columns
        names = [_SAMPLE_TEACHER.get(t) or _SAMPLE_TEACHER.setdefault(t, _teacher_field(t))
                 for _, t, _ in batches]  # fmt: skip
        name_offsets = np.zeros(len(batches) + 1, np.int64)
        np.cumsum([len(f) for f in names], out=name_offsets[1:])
        fields = [
            np.frombuffer(b"".join(names), np.uint8),
            np.ascontiguousarray(robot[rows], "<i4").view(np.uint8),
            np.ascontiguousarray(sample_tick[rows], "<i8").view(np.uint8),
            np.ascontiguousarray(src[rows], "<i4").view(np.uint8),
            np.ascontiguousarray(dst[rows], "<i4").view(np.uint8),
            np.ascontiguousarray(cost[rows], "<f8").view(np.uint8),
            np.ascontiguousarray(failed[rows], np.bool_).view(np.uint8),
        ]
        offsets = np.stack([name_offsets, counts * 4, counts * 8, counts * 4, counts * 4,
                            counts * 8, counts])  # fmt: skip
        at = np.asarray(ticks, np.int64)[[k for k, _, _ in batches]]
        m = len(batches)
        scalars = np.stack([at, np.full(m, episode), np.full(m, swarm)], axis=1)
        payloads = _encode(scalars, _STATE_TAGS, _SAMPLE_FIELDS, fields, offsets, m)
        return [(S.SAMPLES_TOPIC, S.SampleBatch, int(at[j]), payloads[j], episode)
                for j in range(m)]  # fmt: skip

    def samples(
        self,
        tick: int,
        *,
        episode: int,
        teacher: str,
        robot: Any,
        sample_tick: Any,
        src: Any,
        dst: Any,
        cost: Any,
        failed: Any,
        swarm: int = 0,
        topic: str = S.SAMPLES_TOPIC,
    ) -> bool:
        """Record the move samples handed to a teacher (``edlc.SampleBatch``); nothing if empty.

        Args:
            tick: Tick of the hand-in.
            episode: The episode.
            teacher: Receiving teacher.
            robot: Robot of each sample.
            sample_tick: Tick at which each move was made.
            src: Node the robot was at.
            dst: Node it moved (or tried) to.
            cost: Cost paid (failures: the failure penalty).
            failed: Whether the planned hop did not exist.
            swarm: Index of the swarm.
            topic: Topic to write to.

        Returns:
            Whether a message was written.
        """
        if len(np.asarray(src)) == 0:
            return False
        data = _SAMPLES(tick, episode, swarm, teacher, robot, sample_tick, src, dst, cost, failed)
        self._emit(topic, S.SampleBatch, tick, data, episode)
        return True

    def teacher_model(
        self,
        tick: int,
        *,
        episode: int,
        teacher: str,
        version: str,
        epsilon: float,
        edge_src: Any,
        edge_dst: Any,
        edge_cost: Any,
        model_error: float = 0.0,
        topic: str | None = None,
    ) -> None:
        """Record a teacher's model of the graph (``edlc.TeacherModel``).

        Args:
            tick: The tick.
            episode: The episode.
            teacher: Teacher name.
            version: Registry version of the teacher.
            epsilon: Its epsilon.
            edge_src: Source node of every edge of the model.
            edge_dst: Destination node of every edge.
            edge_cost: Modelled cost of every edge.
            model_error: The teacher's model error.
            topic: Topic to write to; default ``/teachers/<teacher>/model``.
        """
        _same_length(("edge_src", "edge_dst", "edge_cost"), (edge_src, edge_dst, edge_cost))
        data = _ENC[S.TeacherModel].encode(
            {
                "tick": tick,
                "episode": episode,
                "teacher": teacher,
                "version": version,
                "epsilon": epsilon,
                "edge_src": edge_src,
                "edge_dst": edge_dst,
                "edge_cost": edge_cost,
                "model_error": model_error,
            }
        )
        self._emit(topic or S.model_topic(teacher), S.TeacherModel, tick, data, episode)

    def xbt_trace(
        self,
        tick: int,
        *,
        episode: int,
        node_ids: Sequence[str],
        node: Any,
        agent: Any,
        status: Any,
        reward: Any,
        swarm: int = 0,
        topic: str = S.TRACE_TOPIC,
    ) -> None:
        """Record the XBT node visits of one tick (``edlc.XbtTrace``).

        Args:
            tick: The tick.
            episode: The episode.
            node_ids: The tree's node ids (e.g. ``"root/2/move"``); pass the same sequence every
                tick (it is encoded once per distinct table).
            node: Index into ``node_ids`` per visit.
            agent: Robot index per visit.
            status: :class:`XbtStatus` code per visit.
            reward: Reward per visit.
            swarm: Index of the swarm.
            topic: Topic to write to.
        """
        n = _same_length(("node", "agent", "status", "reward"), (node, agent, status, reward))
        key = tuple(node_ids)
        table = self._trace_tables.get(key)
        if table is None:
            table = self._trace_tables[key] = _TRACE.encode_strings("node_ids", key)
        idx = np.asarray(node)
        if n and (idx.min() < 0 or idx.max() >= len(key)):
            raise InvalidRecordError(f"node indices must be in 0..{len(key) - 1}")
        head = _TRACE.encode({"tick": tick, "episode": episode, "swarm": swarm})
        body = _TRACE.encode(
            {
                "node": idx,
                "agent": agent,
                "status": _codes(status, S.XbtStatus, "status"),
                "reward": reward,
            }
        )
        self._emit(topic, S.XbtTrace, tick, head + table + body, episode)
