"""Playback of a recorded run: message selection (ticks, episodes, topics) and the per-tick view.

:func:`open_playback` selects messages the way ``rosbag2 play`` / ``mcap cat`` do, by tick range
(``start`` inclusive, ``end`` exclusive, like :func:`edlc.record.read_run`), by episodes
(``A:B``, inclusive, counted from 1 = the first episode of the run) and by topic regular
expressions (``re.search`` on the topic name; include, then exclude). The result, a
:class:`Playback`, holds exactly the recorded messages of the selection: as a :class:`Run`
(``playback.run``, DataFrames per topic), as JSON-ready records in log-time order
(:meth:`Playback.records`, the ``edlc replay --json`` stream) and as one :class:`TickView` per
tick (:meth:`Playback.views`, the live terminal view: activity counts, carrying, rewards of the
tick and cumulative, messages by kind, world events).

An episode range is turned into a tick range from the run's episode boundaries (first and last
tick of each episode in ``/swarm/state``, else the end ticks in ``/episodes``), so every message of
those ticks is selected, also messages that carry no episode field (poses, log lines).
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from edlc.codes import Activity, names
from edlc.record import schemas as S
from edlc.record.decode import parse_messages
from edlc.record.errors import RecordError
from edlc.record.reader import Run
from edlc.record.scan import scan
from edlc.replay.message_json import message_fields

__all__ = [
    "ACTIVITY_NAMES",
    "EpisodeSpan",
    "Playback",
    "PlaybackError",
    "Selection",
    "SwarmRow",
    "TickView",
    "episode_spans",
    "message_fields",
    "open_playback",
    "parse_episodes",
]

ACTIVITY_NAMES = names(Activity)
"""Names of the ``/swarm/state`` activity codes 0..4 (:class:`edlc.codes.Activity`)."""

MESSAGE_KINDS = tuple(k.name.lower() for k in S.MessageKind)


class PlaybackError(RecordError):
    """A playback selection cannot be made (bad ``--episodes`` or topic regex, no episodes)."""


def parse_episodes(text: str) -> tuple[int | None, int | None]:
    """Parse an episode range ``A:B`` (inclusive, from 1; either side optional) or ``A``.

    Args:
        text: ``"2:5"``, ``"3:"``, ``":4"``, ``":"`` or ``"7"``.

    Returns:
        ``(first, last)``, ``None`` for an open side.

    Raises:
        PlaybackError: The text is not of that form, a number is < 1, or ``A > B``.
    """
    m = re.fullmatch(r"\s*(\d*)\s*(:?)\s*(\d*)\s*", text)
    if m is None or (not m.group(2) and not m.group(1)) or (not m.group(2) and m.group(3)):
        raise PlaybackError(f"bad episode range {text!r}: expected A:B, A:, :B or A (from 1)")
    first = int(m.group(1)) if m.group(1) else None
    last = (int(m.group(3)) if m.group(3) else None) if m.group(2) else first
    for value in (first, last):
        if value is not None and value < 1:
            raise PlaybackError(f"bad episode range {text!r}: episodes are counted from 1")
    if first is not None and last is not None and first > last:
        raise PlaybackError(f"bad episode range {text!r}: {first} > {last}")
    return first, last


def _regex(pattern: str | None, option: str) -> re.Pattern[str] | None:
    if pattern is None:
        return None
    try:
        return re.compile(pattern)
    except re.error as exc:
        raise PlaybackError(f"bad {option} regular expression {pattern!r}: {exc}") from None


@dataclass(frozen=True)
class Selection:
    """What to play: a tick range, an episode range and topic patterns (all optional).

    Attributes:
        start: First tick (inclusive).
        end: Tick to stop before (exclusive).
        topics: Regular expression; only topics where ``re.search`` matches.
        exclude: Regular expression; topics where it matches are left out.
        episodes: ``(first, last)`` episode numbers from 1, inclusive (see :func:`parse_episodes`).
    """

    start: int | None = None
    end: int | None = None
    topics: str | None = None
    exclude: str | None = None
    episodes: tuple[int | None, int | None] | None = None

    def topic_filter(self) -> Callable[[str], bool]:
        """The topic predicate of ``topics`` and ``exclude``.

        Raises:
            PlaybackError: A pattern is not a valid regular expression.
        """
        inc, exc = _regex(self.topics, "--topics"), _regex(self.exclude, "--exclude")
        return lambda t: (
            (inc is None or inc.search(t) is not None) and (exc is None or exc.search(t) is None)
        )


@dataclass(frozen=True)
class EpisodeSpan:
    """An episode of a run: recorded number, number from 1, first and last tick."""

    episode: int
    number: int
    first_tick: int
    last_tick: int


def episode_spans(path: str | os.PathLike[str]) -> list[EpisodeSpan]:
    """The episodes of a run with their tick spans, in order.

    From the ``edlc.SwarmState`` topics (first/last tick per episode); for runs without them,
    from the ``edlc.EpisodeSummary`` end ticks (an episode starts after the previous one's end).

    Args:
        path: The run file.

    Returns:
        One :class:`EpisodeSpan` per episode (empty when the run records none).
    """
    head = Run(scan(Path(path), set()), None, None)
    for schema in ("edlc.SwarmState", "edlc.EpisodeSummary"):
        topics = head.topics_with_schema(schema)
        if not topics:
            continue
        run = Run(scan(Path(path), set(topics)), None, None)
        frames = [run.frame(t)[["tick", "episode"]] for t in topics]
        df = pd.concat(frames, ignore_index=True)
        if df.empty:
            continue
        g = df.groupby("episode")["tick"].agg(["min", "max"]).sort_index()
        if schema == "edlc.EpisodeSummary":
            ends = g["max"].to_numpy()
            g["min"] = np.concatenate([[0], ends[:-1] + 1]) if len(ends) else ends
        return [
            EpisodeSpan(int(e), i + 1, int(lo), int(hi))
            for i, (e, lo, hi) in enumerate(zip(g.index, g["min"], g["max"], strict=True))
        ]
    return []


# ------------------------------------------------------------------ the per-tick view model
@dataclass(frozen=True)
class SwarmRow:
    """One swarm at one tick: robots, activity counts, carrying, rewards."""

    swarm: int
    robots: int
    activity: dict[str, int]
    carrying: int
    reward: float
    episode_reward: float
    total_reward: float


@dataclass(frozen=True)
class TickView:
    """Everything the live view shows for one tick.

    Attributes:
        tick: The tick.
        time_s: Simulated time (``tick * dt``) in seconds.
        episode: Episode number from 1 (``None`` outside every known episode).
        swarms: One row per swarm (last known state of swarms without a state this tick).
        messages: Teacher/student messages of this tick by kind.
        messages_total: Messages by kind up to and including this tick.
        events: Texts of the world events of this tick.
    """

    tick: int
    time_s: float
    episode: int | None
    swarms: tuple[SwarmRow, ...]
    messages: dict[str, int]
    messages_total: dict[str, int]
    events: tuple[str, ...] = ()


def _swarm_table(run: Run, ticks: np.ndarray) -> pd.DataFrame:
    """Per (swarm, tick): robots, activity counts, carrying, reward; forward-filled states."""
    states = [run.frame(t) for t in run.topics_with_schema("edlc.SwarmState")]
    states = [s for s in states if not s.empty]
    if states:
        df = pd.concat(states, ignore_index=True)
        act = df["activity"].to_numpy()
        cols = {name: (act == code) for code, name in enumerate(ACTIVITY_NAMES)}
        cols["other"] = (act < 0) | (act >= len(ACTIVITY_NAMES))
        df = df.assign(robots=1, **cols)
        g = df.groupby(["swarm", "tick"]).agg(
            robots=("robots", "sum"),
            carrying=("carrying", "sum"),
            reward=("reward", "sum"),
            **{k: (k, "sum") for k in cols},
        )
    else:
        events = [run.frame(t) for t in run.topics_with_schema("edlc.RewardEvents")]
        events = [e for e in events if not e.empty]
        if not events:
            return pd.DataFrame()
        g = pd.concat(events).groupby(["swarm", "tick"]).agg(reward=("value", "sum"))
    parts = []
    for swarm, sub in g.groupby(level="swarm"):
        sub = sub.droplevel("swarm").reindex(ticks)
        reward = sub["reward"].fillna(0.0)
        sub = sub.ffill()
        sub["reward"] = reward
        sub["total_reward"] = reward.cumsum()
        sub["swarm"] = swarm
        parts.append(sub)
    return pd.concat(parts).rename_axis("tick").reset_index()


@dataclass
class Playback:
    """The messages of a run selected for playback (see :func:`open_playback`).

    Attributes:
        path: The run file.
        selection: The selection asked for.
        start: First tick of the resolved range (``None``: from the beginning).
        end: Tick the resolved range stops before (``None``: to the end).
        topics: The selected topics (sorted).
        spans: The episodes of the whole run.
        run: The selected messages as a :class:`Run`.
    """

    path: Path
    selection: Selection
    start: int | None
    end: int | None
    topics: list[str]
    spans: list[EpisodeSpan]
    run: Run
    _raw: Any = field(repr=False, default=None)

    @property
    def count(self) -> int:
        """Number of selected messages."""
        return sum(info.count for info in self.run.topics.values())

    def episode_of(self, ticks: Any) -> np.ndarray:
        """Recorded episode of every tick (-1 outside every episode span)."""
        ticks = np.asarray(ticks, dtype=np.int64)
        if not self.spans:
            return np.full(len(ticks), -1, dtype=np.int64)
        first = np.array([s.first_tick for s in self.spans])
        last = np.array([s.last_tick for s in self.spans])
        i = np.clip(np.searchsorted(first, ticks, side="right") - 1, 0, len(first) - 1)
        inside = (ticks >= first[i]) & (ticks <= last[i])
        return np.where(inside, np.array([s.episode for s in self.spans])[i], -1)

    def records(self) -> Iterator[dict[str, Any]]:
        """The selected messages in log-time order as JSON-ready dicts (``mcap cat --json`` shape).

        Yields:
            ``{"topic", "tick", "episode", "sequence", "log_time", "publish_time", "data"}``;
            ``episode`` is the message's own field where it has one, else that of its tick
            (``None`` outside every episode); ``data`` is :func:`message_fields`.
        """
        raw = self._raw
        by_channel: dict[int, list[int]] = {}
        for i, m in enumerate(raw.messages):
            by_channel.setdefault(m.channel_id, []).append(i)
        decoded: list[Any] = [None] * len(raw.messages)
        for cid, idx in by_channel.items():
            channel = raw.channels[cid]
            mine = [raw.messages[i] for i in idx]
            parsed, kept, _ = parse_messages(
                raw.schemas.get(channel.schema_id), channel.message_encoding, mine
            )
            value_of = {id(m): v for m, v in zip(kept, parsed, strict=True)}
            for i, m in zip(idx, mine, strict=True):  # a payload that does not parse: its bytes
                decoded[i] = value_of.get(id(m), m.data)
        order = sorted(range(len(raw.messages)), key=lambda i: raw.messages[i].log_time)
        dt = self.run.dt_ns
        ticks = np.array([raw.messages[i].log_time // dt for i in order], dtype=np.int64)
        episodes = self.episode_of(ticks)
        for k, i in enumerate(order):
            m, value = raw.messages[i], decoded[i]
            data = (
                message_fields(value)
                if hasattr(value, "DESCRIPTOR")
                else {"bytes": bytes(value).hex()}
            )
            episode = (
                data.get("episode")
                if isinstance(data.get("episode"), int)
                else (int(episodes[k]) if episodes[k] >= 0 else None)
            )
            yield {
                "topic": raw.channels[m.channel_id].topic,
                "tick": int(ticks[k]),
                "episode": episode,
                "sequence": m.sequence,
                "log_time": m.log_time,
                "publish_time": m.publish_time,
                "data": data,
            }

    def episode_number(self, episode: int) -> int | None:
        """The number from 1 of a recorded episode (``None`` if the run has no such episode)."""
        for span in self.spans:
            if span.episode == episode:
                return span.number
        return None

    def views(self) -> Iterator[TickView]:
        """One :class:`TickView` per tick that has a selected message, in order."""
        ticks = self.run.tick_values
        table = _swarm_table(self.run, ticks)
        rows: dict[int, list[SwarmRow]] = {}
        if not table.empty:
            episodes = self.episode_of(table["tick"].to_numpy())
            table["episode"] = episodes
            table["episode_reward"] = table.groupby(["swarm", "episode"])["reward"].cumsum()
            has_state = "robots" in table
            for rec in table.to_dict("records"):
                if has_state and pd.isna(rec["robots"]):
                    continue  # before the first state of this swarm
                activity = {k: int(rec[k]) for k in (*ACTIVITY_NAMES, "other")} if has_state else {}
                rows.setdefault(int(rec["tick"]), []).append(
                    SwarmRow(
                        swarm=int(rec["swarm"]),
                        robots=int(rec["robots"]) if has_state else 0,
                        activity=activity,
                        carrying=int(rec["carrying"]) if has_state else 0,
                        reward=float(rec["reward"]),
                        episode_reward=float(rec["episode_reward"]),
                        total_reward=float(rec["total_reward"]),
                    )
                )
        kinds: dict[int, dict[str, int]] = {}
        for topic in self.run.topics_with_schema("edlc.TeacherMessages"):
            df = self.run.frame(topic)
            for (tick, kind), n in df.groupby(["tick", "kind"], observed=True).size().items():
                per = kinds.setdefault(int(tick), {})
                per[str(kind)] = per.get(str(kind), 0) + int(n)
        events: dict[int, list[str]] = {}
        for topic in self.run.topics_with_schema("edlc.WorldEvent"):
            df = self.run.frame(topic)
            for tick, text in zip(df["tick"], df["text"], strict=True):
                events.setdefault(int(tick), []).append(str(text))
        total = dict.fromkeys(MESSAGE_KINDS, 0)
        episodes = self.episode_of(ticks)
        numbers = {s.episode: s.number for s in self.spans}
        for tick, episode in zip(ticks.tolist(), episodes.tolist(), strict=True):
            now = {k: kinds.get(tick, {}).get(k, 0) for k in MESSAGE_KINDS}
            total = {k: total[k] + now[k] for k in MESSAGE_KINDS}
            yield TickView(
                tick=tick,
                time_s=tick * self.run.dt_ns / 1e9,
                episode=numbers.get(episode),
                swarms=tuple(rows.get(tick, ())),
                messages=now,
                messages_total=dict(total),
                events=tuple(events.get(tick, ())),
            )


def open_playback(path: str | os.PathLike[str], selection: Selection | None = None) -> Playback:
    """Select the messages of a run for playback.

    Args:
        path: The run file (a complete or a crashed/truncated recording).
        selection: Ticks, episodes and topics; default: everything.

    Returns:
        The :class:`Playback`; its ``run`` has exactly the messages that
        ``read_run(path, topics=playback.topics, start=playback.start, end=playback.end)`` reads.

    Raises:
        PlaybackError: Bad topic pattern, bad tick range, or an episode range that selects no
            episode of the run (or a run without episodes).
        NotMcapError: The file is not an MCAP file.
        OSError: The file cannot be read.
    """
    sel = selection or Selection()
    p = Path(path)
    if p.is_dir():
        raise PlaybackError(f"{p} is a directory, not a run file")
    keep = sel.topic_filter()
    for name, value in (("start", sel.start), ("end", sel.end)):
        if value is not None and value < 0:
            raise PlaybackError(f"--{name} must be a tick >= 0, got {value}")
    if sel.start is not None and sel.end is not None and sel.start >= sel.end:
        raise PlaybackError(f"--start ({sel.start}) must be less than --end ({sel.end})")
    head = Run(scan(p, set()), None, None)
    spans = episode_spans(p)
    start, end = sel.start, sel.end
    if sel.episodes is not None:
        first, last = sel.episodes
        chosen = [
            s
            for s in spans
            if (first is None or s.number >= first) and (last is None or s.number <= last)
        ]
        if not chosen:
            have = f"episodes 1..{len(spans)}" if spans else "no episodes"
            raise PlaybackError(f"no episode in {first or ''}:{last or ''} (the run has {have})")
        lo, hi = chosen[0].first_tick, chosen[-1].last_tick + 1
        start = lo if start is None else max(start, lo)
        end = hi if end is None else min(end, hi)
    topics = sorted(t for t in head.topics if keep(t))
    raw = scan(p, set(topics), start, end)
    return Playback(
        path=p,
        selection=sel,
        start=start,
        end=end,
        topics=topics,
        spans=spans,
        run=Run(raw, start, end),
        _raw=raw,
    )
