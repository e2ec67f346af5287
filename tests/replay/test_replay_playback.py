"""Playback selection: exactly the recorded messages of a tick/episode/topic range; the views."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from replay_synth import ACTIVITY_NAMES_SYNTH, SynthRun

from edlc.record import read_run
from edlc.replay.playback import (
    ACTIVITY_NAMES,
    PlaybackError,
    Selection,
    episode_spans,
    open_playback,
    parse_episodes,
)

PATTERNS = [None, "^/swarm", "poses", "^/(rewards|messages)$", "world", "^/xbt/", "nothing-here"]
TICKS = st.one_of(st.none(), st.integers(0, 30))
EPISODE = st.one_of(st.none(), st.integers(1, 4))


def _expected_range(synth: SynthRun, sel: Selection) -> tuple[int | None, int | None]:
    """Tick range of a selection, computed from what the generator wrote (8 ticks/episode)."""
    start, end = sel.start, sel.end
    if sel.episodes is not None:
        per = synth.ticks // synth.episodes
        first, last = sel.episodes
        lo = ((first or 1) - 1) * per
        hi = min(last or synth.episodes, synth.episodes) * per
        start = lo if start is None else max(start, lo)
        end = hi if end is None else min(end, hi)
    return start, end


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    start=TICKS,
    end=TICKS,
    include=st.sampled_from(PATTERNS),
    exclude=st.sampled_from(PATTERNS),
    first=EPISODE,
    last=EPISODE,
    use_episodes=st.booleans(),
)
def test_selection_has_exactly_the_messages_read_run_reads(
    synth: SynthRun,
    start: int | None,
    end: int | None,
    include: str | None,
    exclude: str | None,
    first: int | None,
    last: int | None,
    use_episodes: bool,
) -> None:
    episodes = (first, last) if use_episodes else None
    sel = Selection(start=start, end=end, topics=include, exclude=exclude, episodes=episodes)
    bad_range = start is not None and end is not None and start >= end
    bad_episodes = episodes is not None and (
        (first is not None and first > synth.episodes)
        or (first is not None and last is not None and first > last)
    )
    if bad_range or bad_episodes:
        with pytest.raises(PlaybackError):
            open_playback(synth.path, sel)
        return
    pb = open_playback(synth.path, sel)
    all_topics = read_run(synth.path).topics
    topics = sorted(
        t
        for t in all_topics
        if (include is None or re.search(include, t))
        and (exclude is None or not re.search(exclude, t))
    )
    lo, hi = _expected_range(synth, sel)
    assert (pb.start, pb.end) == (lo, hi)
    assert pb.topics == topics
    ref = read_run(synth.path, topics=topics, start=lo, end=hi)
    got = {t: i.count for t, i in pb.run.topics.items() if t in topics}
    assert got == {t: ref.topics[t].count for t in topics}
    records = list(pb.records())
    assert len(records) == sum(got.values()) == pb.count
    per_topic: dict[str, int] = {}
    for r in records:
        per_topic[r["topic"]] = per_topic.get(r["topic"], 0) + 1
        assert (lo is None or r["tick"] >= lo) and (hi is None or r["tick"] < hi)
    assert per_topic == {t: n for t, n in got.items() if n}
    times = [r["log_time"] for r in records]
    assert times == sorted(times)


def test_parse_episodes_forms() -> None:
    assert parse_episodes("2:5") == (2, 5)
    assert parse_episodes("3:") == (3, None)
    assert parse_episodes(":4") == (None, 4)
    assert parse_episodes(":") == (None, None)
    assert parse_episodes("7") == (7, 7)
    assert parse_episodes(" 2 : 3 ") == (2, 3)


@pytest.mark.parametrize("text", ["", "a:b", "1-3", "0:2", "3:1", "1:2:3", "-1", "1.5"])
def test_parse_episodes_rejects(text: str) -> None:
    with pytest.raises(PlaybackError, match="episode"):
        parse_episodes(text)


def test_bad_regex_is_a_playback_error(synth: SynthRun) -> None:
    with pytest.raises(PlaybackError, match="--topics"):
        open_playback(synth.path, Selection(topics="(unclosed"))
    with pytest.raises(PlaybackError, match="--exclude"):
        open_playback(synth.path, Selection(exclude="[z-a]"))


def test_episode_spans_follow_the_recorded_episodes(synth: SynthRun) -> None:
    spans = episode_spans(synth.path)
    assert [(s.episode, s.number, s.first_tick, s.last_tick) for s in spans] == [
        (1, 1, 0, 7),
        (2, 2, 8, 15),
        (3, 3, 16, 23),
    ]


def test_records_decode_the_fields(synth: SynthRun) -> None:
    pb = open_playback(synth.path, Selection(topics="^/(rewards|swarm/poses|log)$"))
    records = list(pb.records())
    rewards = read_run(synth.path, topics=["/rewards"]).frame("/rewards")
    got = [r for r in records if r["topic"] == "/rewards"]
    assert np.concatenate([r["data"]["value"] for r in got]).tolist() == rewards["value"].tolist()
    kinds = [k for r in got for k in r["data"]["kind"]]
    assert kinds == [str(k) for k in rewards["kind"]]
    poses = read_run(synth.path, topics=["/swarm/poses"]).frame("/swarm/poses")
    xs = [x for r in records if r["topic"] == "/swarm/poses" for x in r["data"]["x"]]
    assert xs == poses["x"].tolist()
    logs = [r for r in records if r["topic"] == "/log"]
    assert [r["data"]["level"] for r in logs] == ["info", "warning", "info", "info"]
    # A message without an episode field gets its tick's episode.
    assert [r["episode"] for r in logs] == [1, 2, 2, 3]
    assert all(r["episode"] == r["data"]["episode"] for r in got)


def test_views_match_the_frames(synth: SynthRun) -> None:
    assert ACTIVITY_NAMES == ACTIVITY_NAMES_SYNTH
    pb = open_playback(synth.path, Selection(episodes=(2, 3)))
    views = list(pb.views())
    state = read_run(synth.path, topics=["/swarm/state"], start=8, end=24).frame("/swarm/state")
    msgs = read_run(synth.path, topics=["/messages"], start=8, end=24).frame("/messages")
    assert [v.tick for v in views] == list(range(8, 24))
    assert {v.episode for v in views} == {2, 3}
    total = {0: 0.0, 1: 0.0}
    episode = {(s, e): 0.0 for s in (0, 1) for e in (2, 3)}
    so_far = {"plan_request": 0, "plan": 0, "report": 0}
    for v in views:
        assert [r.swarm for r in v.swarms] == [0, 1]
        for row in v.swarms:
            cur = state[(state.tick == v.tick) & (state.swarm == row.swarm)]
            assert row.robots == len(cur) == synth.robots
            for code, name in enumerate(ACTIVITY_NAMES):
                assert row.activity[name] == int((cur.activity == code).sum())
            assert row.carrying == int(cur.carrying.sum())
            assert row.reward == pytest.approx(cur.reward.sum())
            total[row.swarm] += cur.reward.sum()
            episode[(row.swarm, v.episode)] += cur.reward.sum()
            assert row.total_reward == pytest.approx(total[row.swarm])
            assert row.episode_reward == pytest.approx(episode[(row.swarm, v.episode)])
        now = msgs[msgs.tick == v.tick]["kind"].astype(str).value_counts().to_dict()
        assert {k: n for k, n in v.messages.items() if n} == now
        so_far = {k: so_far[k] + v.messages[k] for k in so_far}
        assert v.messages_total == so_far
        assert v.events == (
            ("catastrophic damage: -4 +0 edges, cost noise 0",) if v.tick == 8 else ()
        )
