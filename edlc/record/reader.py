"""Reading a recorded run: :func:`read_run` -> :class:`Run` with metadata, attachments and frames.

``read_run`` reads the records once (only the selected topics and ticks; a complete file through
its summary and chunk index, a crashed or truncated one by a tolerant streaming read) and decodes
each topic into DataFrames on first access of :meth:`Run.frame`. The messages of a topic are kept
as one :class:`~edlc.record._columns.MessageBatch` and decoded all at once by compiled kernels
(:mod:`edlc.record._bulk`); whatever they do not read exactly as protobuf does is parsed message
by message, so the frames are the same either way.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from mcap.records import Message, Metadata

from edlc.record import schemas as S
from edlc.record._columns import MessageBatch
from edlc.record.decode import DEFAULT_TABLE, decode_tables, parse_messages, unfit_channel
from edlc.record.errors import (
    IncompleteRecordingWarning,
    InvalidRecordError,
    RecordError,
    UnknownTopicError,
)
from edlc.record.scan import RawRecording, scan

__all__ = ["AttachmentData", "Run", "RunInfo", "TopicInfo", "read_all", "read_run"]


@dataclass(frozen=True)
class AttachmentData:
    """An attachment of a run: name, media type, content and its ``log_time`` (ns)."""

    name: str
    media_type: str
    data: bytes
    log_time: int = 0

    def text(self) -> str:
        """The content decoded as UTF-8."""
        return self.data.decode()


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a run: schema name, message encoding and the number of messages read."""

    topic: str
    schema: str
    encoding: str
    count: int


@dataclass(frozen=True)
class RunInfo:
    """The ``edlc.run`` metadata record, decoded (every value is stored JSON-encoded)."""

    dt_ns: int
    seed: int | None = None
    config: dict[str, Any] = field(default_factory=dict)
    versions: dict[str, str] = field(default_factory=dict)
    teacher_versions: dict[str, str] = field(default_factory=dict)
    design_digest: str = ""
    format: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_metadata(cls, data: dict[str, str]) -> RunInfo:
        """Decode the ``edlc.run`` record (``dt_ns`` 1 when absent: ticks = ns).

        Metadata has no CRC, so every value is checked: a damaged record gives one
        :class:`~edlc.record.errors.RecordError` naming the field, never a bare ``ValueError``.
        """
        values: dict[str, Any] = {}
        for key, raw in data.items():
            try:
                values[key] = json.loads(raw)
            except (ValueError, RecursionError):
                values[key] = raw
        known = {
            "dt_ns",
            "seed",
            "config",
            "versions",
            "teacher_versions",
            "design_digest",
            "format",
        }
        dt_ns = values.get("dt_ns", 1)
        if isinstance(dt_ns, bool) or not isinstance(dt_ns, int) or not 1 <= dt_ns <= _MAX_DT_NS:
            raise RecordError(f"edlc.run metadata: dt_ns: {dt_ns!r} is not a tick length in ns")
        seed = values.get("seed")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
            raise RecordError(f"edlc.run metadata: seed: {seed!r} is not an integer")
        tables = {}
        for key in ("config", "versions", "teacher_versions"):
            value = values.get(key) or {}
            if not isinstance(value, dict):
                raise RecordError(f"edlc.run metadata: {key}: not a JSON object")
            tables[key] = value
        return cls(
            dt_ns=dt_ns,
            seed=seed,
            config=tables["config"],
            versions=tables["versions"],
            teacher_versions=tables["teacher_versions"],
            design_digest=str(values.get("design_digest", "") or ""),
            format=str(values.get("format", "") or ""),
            extra={k: v for k, v in values.items() if k not in known},
        )


_MAX_LOG_TIME = 2**63
"""Log times from here on (292 years at 1 ns) are damaged: they do not fit int64 tick columns."""
_MAX_DT_NS = 10**15
"""Longest tick a recording may declare (11.6 days): anything above is a damaged record."""


class Run:
    """A recorded run, as read by :func:`read_run`.

    Attributes:
        path: The file.
        complete: The file was closed properly (it has a valid summary).
        damaged: Some records of a complete file could not be read, or were copies of others,
            or its summary could not be used (see ``warnings``).
        data_complete: No message is missing (a truncation hit at most the summary).
        warnings: What went wrong while reading (empty for a complete file).
        metadata: Metadata record name -> its (raw, string) key/values.
        info: The decoded ``edlc.run`` record.
        attachments: Attachment name -> :class:`AttachmentData`.
        topics: Topic -> :class:`TopicInfo` (counts of the messages read).
        statistics: The summary's statistics record (complete files; counts of the whole file).
        bytes_read: Bytes of the file read intact; ``size``: the file size.
    """

    def __init__(self, raw: RawRecording, start: int | None, end: int | None) -> None:
        self.path = raw.path
        self.complete = raw.complete
        self.data_complete = raw.data_complete
        self.bytes_read = raw.bytes_read
        self.size = raw.size
        self.start, self.end = start, end
        self.statistics = raw.statistics if raw.complete else None
        self.warnings: list[str] = []
        self.metadata: dict[str, dict[str, str]] = {}
        for record in raw.metadata:
            self._add_metadata(record)
        try:
            self.info = RunInfo.from_metadata(self.metadata.get(S.RUN_METADATA, {}))
        except RecordError as exc:
            raise RecordError(f"{self.path}: {exc}") from None
        if S.RUN_METADATA not in self.metadata:
            self.warnings.append(f"no {S.RUN_METADATA} metadata record: ticks are log times in ns")
        self.attachments = {
            a.name: AttachmentData(a.name, a.media_type, bytes(a.data), a.log_time)
            for a in raw.attachments
        }
        self._schemas = raw.schemas
        self._channels = {c.topic: c for c in raw.channels.values()}
        batches = raw.batches
        if batches is None:  # read message by message (streamed): the same, as batches
            by_channel: dict[int, list[Message]] = {}
            for m in raw.messages:
                by_channel.setdefault(m.channel_id, []).append(m)
            batches = {c: MessageBatch.from_messages(c, ms) for c, ms in by_channel.items()}
        late = 0
        kept: dict[int, MessageBatch] = {}
        for cid, batch in batches.items():
            fit = batch.log_time < _MAX_LOG_TIME  # a damaged time: no tick to file it under
            if not fit.all():
                late += len(batch) - int(fit.sum())
                batch = batch.take(fit)
            if len(batch):
                kept[cid] = batch
        count = sum(len(b) for b in kept.values())
        self._messages: dict[str, Sequence[Message]] = {
            raw.channels[cid].topic: batch for cid, batch in kept.items()
        }
        self.topics: dict[str, TopicInfo] = {}
        for topic, channel in sorted(self._channels.items()):
            schema = self._schemas.get(channel.schema_id)
            self.topics[topic] = TopicInfo(
                topic,
                schema.name if schema else "",
                channel.message_encoding,
                len(self._messages.get(topic, ())),
            )
        times = (
            np.unique(np.concatenate([b.log_time for b in kept.values()]).astype(np.int64))
            if kept
            else np.zeros(0, dtype=np.int64)
        )
        self._ticks = np.unique(times // self.info.dt_ns).astype(np.int64)
        self._tables: dict[str, dict[str, pd.DataFrame]] = {}
        if not raw.complete:
            lost = (
                "no message is missing (only the summary was cut off)"
                if raw.data_complete
                else f"messages after byte {raw.bytes_read} of {raw.size} are lost "
                "(written after the last flush)"
            )
            self.warnings.append(
                f"{raw.path} is incomplete (no valid summary; {raw.error or 'not closed'}): "
                f"read by streaming, {count} messages recovered; {lost}"
            )
        elif raw.summary_error is not None:
            self.warnings.append(
                f"{raw.path}: its summary is damaged ({raw.summary_error}) and was skipped: "
                "read by streaming"
            )
        elif raw.streamed:
            self.warnings.append(f"{raw.path} has no summary or chunk index: read by streaming")
        if raw.duplicate_chunks:
            self.warnings.append(
                f"{raw.path}: {len(raw.duplicate_chunks)} duplicated chunk(s) skipped (the first "
                f"at byte {raw.duplicate_chunks[0]}: a copy of an earlier chunk); their messages "
                "were read once"
            )
        if raw.damaged_chunks:
            offset, why = raw.damaged_chunks[0]
            self.warnings.append(
                f"{raw.path}: {len(raw.damaged_chunks)} damaged chunk(s) skipped (the first at "
                f"byte {offset}: {why}); their messages are lost, the rest was read"
            )
        if raw.damaged_attachments:
            self.warnings.append(
                f"{raw.path}: damaged attachment(s) left out: {', '.join(raw.damaged_attachments)}"
            )
        if raw.stray_messages or late:
            self.warnings.append(
                f"{raw.path}: {raw.stray_messages + late} message(s) skipped: unknown channel "
                "or a log time out of range"
            )
        self.damaged = bool(
            raw.damaged_chunks
            or raw.damaged_attachments
            or raw.stray_messages
            or late
            or raw.duplicate_chunks
            or raw.summary_error is not None
        )

    def _add_metadata(self, record: Metadata) -> None:
        self.metadata[record.name] = dict(record.metadata)

    @property
    def config(self) -> dict[str, Any]:
        """The run configuration from ``edlc.run``."""
        return self.info.config

    @property
    def dt_ns(self) -> int:
        """Duration of one tick in ns."""
        return self.info.dt_ns

    @property
    def tick_values(self) -> np.ndarray:
        """The distinct ticks that have at least one message read (sorted)."""
        return self._ticks

    @property
    def ticks(self) -> int:
        """Number of distinct ticks with at least one message read."""
        return len(self._ticks)

    @property
    def last_tick(self) -> int | None:
        """The last tick read (``None`` when no message was read)."""
        return int(self._ticks[-1]) if len(self._ticks) else None

    @property
    def duration_ns(self) -> int:
        """Simulated time from the first to the last message read, in ns."""
        return int(self._ticks[-1] - self._ticks[0]) * self.dt_ns if len(self._ticks) else 0

    @property
    def episodes(self) -> int:
        """Number of distinct episodes: from episode summaries, else from swarm states."""
        for schema in ("edlc.EpisodeSummary", "edlc.SwarmState"):
            topics = [t for t in self.topics_with_schema(schema) if self.topics[t].count]
            if topics:
                values = np.concatenate([self.frame(t)["episode"].to_numpy() for t in topics])
                return len(np.unique(values))
        return 0

    def topics_with_schema(self, schema: str) -> list[str]:
        """The topics whose schema is ``schema``, e.g. ``edlc.SwarmState``."""
        return [t for t, info in self.topics.items() if info.schema == schema]

    def file_counts(self) -> dict[str, int]:
        """Messages per topic in the whole file (summary statistics), else the counts read."""
        if self.statistics is None:
            return {t: info.count for t, info in self.topics.items()}
        by_id = self.statistics.channel_message_counts
        return {t: int(by_id.get(c.id, 0)) for t, c in sorted(self._channels.items())}

    def _check_topic(self, topic: str) -> None:
        if topic not in self._channels:
            known = ", ".join(sorted(self._channels)) or "none"
            raise UnknownTopicError(f"no topic {topic!r} in {self.path} (topics: {known})")

    def frame(self, topic: str, table: str | None = None) -> pd.DataFrame:
        """The messages of a topic as a DataFrame (long format, see :mod:`edlc.record.decode`).

        Args:
            topic: The topic, e.g. ``/swarm/state``.
            table: For topics with several tables: ``/world/graph`` has ``edges`` (default) and
                ``nodes``.

        Returns:
            The DataFrame (columns ``tick, episode, swarm, robot, ...`` for swarm states);
            empty (no rows) when no message of the topic was read.

        Raises:
            UnknownTopicError: The file has no such topic or the topic no such table.
        """
        self._check_topic(topic)
        tables = self._tables.get(topic)
        if tables is None:
            channel = self._channels[topic]
            try:
                tables, skipped = decode_tables(
                    self._schemas.get(channel.schema_id),
                    channel.message_encoding,
                    self._messages.get(topic, []),
                    self.dt_ns,
                    topic,
                )
            except InvalidRecordError as exc:
                raise InvalidRecordError(f"{self.path}: topic {topic}: {exc}") from None
            if not self._unfit(topic) and skipped:
                self._damaged(
                    f"{self.path}: topic {topic}: {skipped} damaged message(s) skipped "
                    f"(they do not parse or their values are invalid); the rest was read"
                )
            self._tables[topic] = tables
        name = table or DEFAULT_TABLE
        if name not in tables:
            names = ", ".join(t for t in tables if t != DEFAULT_TABLE) or DEFAULT_TABLE
            raise UnknownTopicError(f"topic {topic} has no table {name!r} (tables: {names})")
        return tables[name]

    def messages(self, topic: str) -> list[Any]:
        """The decoded protobuf messages of a topic (typed access to every field).

        Args:
            topic: The topic.

        Returns:
            One protobuf message per recorded message, in file order.
        """
        self._check_topic(topic)
        channel = self._channels[topic]
        try:
            parsed, _, skipped = parse_messages(
                self._schemas.get(channel.schema_id),
                channel.message_encoding,
                self._messages.get(topic, []),
                topic,
            )
        except InvalidRecordError as exc:
            raise InvalidRecordError(f"{self.path}: topic {topic}: {exc}") from None
        if not self._unfit(topic) and skipped:
            self._damaged(f"{self.path}: topic {topic}: {skipped} damaged message(s) skipped")
        return parsed

    def _unfit(self, topic: str) -> bool:
        """Whether the topic's channel is unfit (:func:`~edlc.record.decode.unfit_channel`).

        If it is, warn (once) naming why: none of its messages is read.
        """
        channel = self._channels[topic]
        why = unfit_channel(topic, self._schemas.get(channel.schema_id), channel.message_encoding)
        if why is None:
            return False
        count = len(self._messages.get(topic, ()))
        what = f"all its {count} message(s) are" if count else "its messages are"
        self._damaged(f"{self.path}: topic {topic}: damaged channel: {what} skipped ({why})")
        return True

    def _damaged(self, text: str) -> None:
        """Note (once) and warn that part of the file could not be read."""
        if text not in self.warnings:
            self.warnings.append(text)
            warnings.warn(text, IncompleteRecordingWarning, stacklevel=3)

    def __repr__(self) -> str:
        state = "complete" if self.complete else "incomplete"
        return f"Run({str(self.path)!r}, {state}, ticks={self.ticks}, topics={len(self.topics)})"


def read_all(path: str | os.PathLike[str]) -> Run:
    """Read a run and decode every table of every topic (quietly: warnings stay in the Run).

    What ``recover`` checks its copy with and what the fuzz suite reads damaged files with.

    Raises:
        RecordError: The file, or a topic in it, cannot be read.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = read_run(path)
        for topic in run.topics:
            run.frame(topic)
            if run.topics[topic].schema == "edlc.GraphSnapshot":
                run.frame(topic, "nodes")
    return run


def read_run(
    path: str | os.PathLike[str],
    topics: Iterable[str] | None = None,
    start: int | None = None,
    end: int | None = None,
    *,
    warn: bool = True,
) -> Run:
    """Read a recorded run.

    Args:
        path: The MCAP file.
        topics: Only these topics (``None``: all). Unknown topics are ignored.
        start: First tick to read (inclusive); ``None``: from the beginning.
        end: Tick to stop before (exclusive, like ``range``); ``None``: to the end.
        warn: Issue an :class:`IncompleteRecordingWarning` when the file is incomplete (the
            same text is always in ``Run.warnings``).

    Returns:
        The :class:`Run`. For a file without a valid summary (a killed or truncated recording)
        every message up to the last complete chunk is read, ``complete`` is ``False`` and
        ``warnings`` says what was lost.

    Raises:
        NotMcapError: The file is not an MCAP file.
        InvalidRecordError: ``start`` or ``end`` is negative.
        OSError: The file cannot be read.

    Example:
        >>> import edlc
        >>> run = edlc.read_run("runs/small-dp-s0.mcap")  # doctest: +SKIP
        >>> run.frame("/episodes")[["episode", "teacher", "reward"]]  # doctest: +SKIP
    """
    for name, value in (("start", start), ("end", end)):
        if value is not None and value < 0:
            raise InvalidRecordError(f"{name} must be a tick >= 0, got {value}")
    wanted = None if topics is None else set(topics)
    raw = scan(Path(path), wanted, start, end, bulk=True)
    run = Run(raw, start, end)
    if warn and (not run.complete or run.damaged):
        for text in run.warnings:
            warnings.warn(text, IncompleteRecordingWarning, stacklevel=2)
    return run
