"""Comparison of two recorded runs, message by message: :func:`diff_runs`.

Per topic the messages of both files are taken in log-time order (file order among equal log
times) and compared pairwise by log time and payload bytes; a topic differs from the first pair
that is not equal, or where one side has no more messages, and also when its schema name differs.
Metadata and attachments are not compared (they hold package versions, which may differ between
two machines that record the same messages). Two runs are *identical* when every topic of either
has the same messages on both sides. An episode range compares only the messages logged in those
episodes (a cut against the same range of its parent).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from edlc.record.errors import RecordError
from edlc.record.scan import RawRecording, scan

__all__ = ["DiffReport", "TopicDiff", "diff_runs"]


@dataclass(frozen=True)
class TopicDiff:
    """One topic of a comparison.

    Attributes:
        topic: The topic.
        count_a: Messages in the first run.
        count_b: Messages in the second run.
        first_index: Index (in log-time order) of the first differing message, ``None`` if equal.
        first_tick: Tick of that message (the earlier of the two), ``None`` if equal.
        schema_a: Schema name in the first run (``""`` when absent there).
        schema_b: Schema name in the second run.
    """

    topic: str
    count_a: int
    count_b: int
    first_index: int | None = None
    first_tick: int | None = None
    schema_a: str = ""
    schema_b: str = ""

    @property
    def identical(self) -> bool:
        """No difference on this topic."""
        return self.first_index is None


@dataclass
class DiffReport:
    """The comparison of two runs (see :func:`diff_runs`)."""

    a: Path
    b: Path
    topics: list[TopicDiff] = field(default_factory=list)
    complete_a: bool = True
    complete_b: bool = True

    @property
    def identical(self) -> bool:
        """Every topic has the same messages in both runs."""
        return all(t.identical for t in self.topics)

    @property
    def messages(self) -> tuple[int, int]:
        """Number of messages in each run."""
        return sum(t.count_a for t in self.topics), sum(t.count_b for t in self.topics)

    @property
    def first(self) -> TopicDiff | None:
        """The topic with the earliest difference (ties: alphabetical), ``None`` if identical."""
        differ = [t for t in self.topics if not t.identical]
        return min(differ, key=lambda t: (t.first_tick, t.topic)) if differ else None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        first = self.first
        return {
            "a": str(self.a),
            "b": str(self.b),
            "identical": self.identical,
            "complete": {"a": self.complete_a, "b": self.complete_b},
            "messages": {"a": self.messages[0], "b": self.messages[1]},
            "first_difference": None
            if first is None
            else {"tick": first.first_tick, "topic": first.topic, "index": first.first_index},
            "topics": [
                {
                    "topic": t.topic,
                    "a": t.count_a,
                    "b": t.count_b,
                    "identical": t.identical,
                    "first_difference_tick": t.first_tick,
                    "first_difference_index": t.first_index,
                    "schema_a": t.schema_a,
                    "schema_b": t.schema_b,
                }
                for t in self.topics
            ],
        }


def _by_topic(raw: RawRecording) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {c.topic: [] for c in raw.channels.values()}
    for m in raw.messages:
        out[raw.channels[m.channel_id].topic].append(m)
    for msgs in out.values():
        msgs.sort(key=lambda m: m.log_time)  # stable: file order among equal log times
    return out


def _schemas(raw: RawRecording) -> dict[str, str]:
    out = {}
    for c in raw.channels.values():
        schema = raw.schemas.get(c.schema_id)
        out[c.topic] = schema.name if schema is not None else ""
    return out


def _first_difference(ma: list[Any], mb: list[Any]) -> int | None:
    for i, (x, y) in enumerate(zip(ma, mb, strict=False)):
        if x.log_time != y.log_time or x.data != y.data:
            return i
    return None if len(ma) == len(mb) else min(len(ma), len(mb))


def _dt(raw: RawRecording) -> int:
    return max(raw.dt_ns, 1)


def _ticks_per_episode(raw: RawRecording) -> int:
    """The run's ticks per episode, from its ``edlc.run`` record."""
    import json

    for record in raw.metadata:
        if record.name == "edlc.run":
            try:
                config = json.loads(record.metadata.get("config", "{}"))
                return int(config["scenario"]["ticks"])
            except (ValueError, KeyError, TypeError):
                break
    raise RecordError(f"{raw.path}: no edlc run configuration: an episode range needs one")


def _in_episodes(raw: RawRecording, episodes: tuple[int | None, int | None]) -> None:
    """Keep only the messages of episodes ``first..last`` (inclusive, from 1; None: open)."""
    per = _ticks_per_episode(raw) * _dt(raw)
    first, last = episodes
    lo = 0 if first is None else (first - 1) * per
    hi = None if last is None else last * per
    raw.messages = [m for m in raw.messages if m.log_time >= lo and (hi is None or m.log_time < hi)]


def diff_runs(
    a: str | os.PathLike[str],
    b: str | os.PathLike[str],
    *,
    episodes: tuple[int | None, int | None] | None = None,
) -> DiffReport:
    """Compare the messages of two runs topic by topic.

    Args:
        a: The first run file.
        b: The second run file (crashed/truncated recordings are compared as far as readable).
        episodes: Compare only the messages of these episodes (``(first, last)``, inclusive,
            from 1, ``None`` for an open side), each run's by its own ticks per episode: e.g. a
            cut (``edlc cut``) against the same range of its parent.

    Returns:
        The :class:`DiffReport` (``identical``, per-topic counts and first differing tick).

    Raises:
        NotMcapError: A file is not an MCAP file.
        RecordError: A path is a directory.
        OSError: A file cannot be read.
    """
    pa, pb = Path(a), Path(b)
    for p in (pa, pb):
        if p.is_dir():
            raise RecordError(f"{p} is a directory, not a run file")
    ra, rb = scan(pa), scan(pb)
    if episodes is not None:
        for raw in (ra, rb):
            _in_episodes(raw, episodes)
    ta, tb = _by_topic(ra), _by_topic(rb)
    sa, sb = _schemas(ra), _schemas(rb)
    report = DiffReport(pa, pb, complete_a=ra.complete, complete_b=rb.complete)
    for topic in sorted(set(ta) | set(tb)):
        ma, mb = ta.get(topic, []), tb.get(topic, [])
        index = _first_difference(ma, mb)
        if index is None and sa.get(topic, "") != sb.get(topic, ""):
            index = 0
        tick = None
        if index is not None:
            ticks = [m[index].log_time // _dt(r) for m, r in ((ma, ra), (mb, rb)) if index < len(m)]
            tick = int(min(ticks)) if ticks else 0
        report.topics.append(
            TopicDiff(topic, len(ma), len(mb), index, tick, sa.get(topic, ""), sb.get(topic, ""))
        )
    return report
