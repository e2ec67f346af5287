"""The typed write methods of :class:`edlc.record.Recorder` for teachers and XBT traces.

Topics ``/messages`` (edlc.TeacherMessages), ``/episodes`` (edlc.EpisodeSummary),
``/teachers/<name>/model`` (edlc.TeacherModel) and ``/xbt/trace`` (edlc.XbtTrace).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from edlc.record import schemas as S
from edlc.record._teacher_message import encode_teacher_message
from edlc.record._topics import _ENC, WriterBase, _codes, _same_length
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


def _python(column: Any) -> list[Any]:
    """A column as Python numbers (a list as it is: the field encoders call ``int``/``float``)."""
    return column if type(column) is list else np.asarray(column).tolist()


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
