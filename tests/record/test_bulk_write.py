"""The bulk writers (a window of ticks encoded at once) against the per-tick methods and protobuf.

``Recorder.tick_batch``, ``messages_batch`` and ``samples_batch`` (``edlc/record/_bulk_write.py``)
must give, message for message, the bytes of ``swarm_state``/``poses``/``rewards``, ``messages``
and ``samples``; and ``emit_batch`` the file those write one by one (chunks cut in the same
places). Random windows: robots, ticks (varint lengths across 127/128 and 16383/16384), episode
and swarm 0 (left out) or not, negative node ids, ``-0.0`` and NaN rewards, empty ticks.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from edlc.record import Recorder
from edlc.record import schemas as S

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


class _Captured(Recorder):
    """A Recorder that keeps each message's payload instead of writing it."""

    def __init__(self) -> None:
        super().__init__(io.BytesIO(), dt_ns=1_000_000_000)
        self.kept: list[tuple[str, Any, int, bytes, int | None]] = []

    def _emit(self, topic: str, message_class: Any, tick: int, data: bytes,
              episode: int | None = None) -> None:  # fmt: skip
        self.kept.append((topic, message_class, int(tick), bytes(data), episode))


def _floats(n: int) -> st.SearchStrategy[np.ndarray]:
    values = st.one_of(
        st.floats(allow_nan=True, allow_infinity=True, width=64), st.sampled_from([0.0, -0.0])
    )
    return st.lists(values, min_size=n, max_size=n).map(lambda v: np.array(v, np.float64))


def _coords(n: int) -> st.SearchStrategy[np.ndarray]:
    values = st.floats(-1e30, 1e30, allow_nan=False)  # (positions: within float32's range)
    return st.lists(values, min_size=n, max_size=n).map(lambda v: np.array(v, np.float64))


@st.composite
def windows(draw: Any) -> dict[str, Any]:
    w, n = draw(st.integers(1, 6)), draw(st.integers(1, 5))
    first = draw(st.sampled_from([0, 1, 120, 16380, 2**40]))
    ints = st.integers(-(2**31), 2**31 - 1)
    per = lambda: np.array(draw(st.lists(ints, min_size=w * n, max_size=w * n)), np.int32)  # noqa: E731
    counts = draw(st.lists(st.integers(0, 3), min_size=w, max_size=w))
    m = sum(counts)
    return {
        "ticks": np.arange(first, first + w, dtype=np.int64),
        "episode": draw(st.sampled_from([0, 1, 300])),
        "swarm": draw(st.sampled_from([0, 2])),
        "node": per().reshape(w, n),
        "target": per().reshape(w, n),
        "carrying": np.array(
            draw(st.lists(st.booleans(), min_size=w * n, max_size=w * n)), bool
        ).reshape(w, n),
        "teacher": per().reshape(w, n),
        "reward": draw(_floats(w * n)).reshape(w, n),
        "activity": np.array(
            draw(st.lists(st.integers(0, 6), min_size=w * n, max_size=w * n)), np.int8
        ).reshape(w, n),
        "x": draw(_coords(w * n)).reshape(w, n),
        "y": draw(_coords(w * n)).reshape(w, n),
        "events": (
            np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            np.array(draw(st.lists(ints, min_size=m, max_size=m)), np.int32),
            np.array(draw(st.lists(st.integers(0, 3), min_size=m, max_size=m)), np.int8),
            draw(_floats(m)),
        ),
        "poses_every": draw(st.sampled_from([1, 2, 5])),
        "state_every": draw(st.sampled_from([1, 3])),
    }


@SETTINGS
@given(window=windows())
def test_tick_batch_is_the_per_tick_methods_message_for_message(window: dict[str, Any]) -> None:
    rec = _Captured()
    start, robot, kind, value = window["events"]
    for k, tick in enumerate(window["ticks"].tolist()):
        if tick % window["state_every"] == 0:
            rec.swarm_state(
                tick, episode=window["episode"], node=window["node"][k],
                target=window["target"][k], carrying=window["carrying"][k],
                teacher=window["teacher"][k], reward=window["reward"][k],
                activity=window["activity"][k], swarm=window["swarm"],
            )  # fmt: skip
        if tick % window["poses_every"] == 0:
            rec.poses(tick, window["x"][k], window["y"][k], swarm=window["swarm"])
        a, b = start[k], start[k + 1]
        rec.rewards(tick, episode=window["episode"], robot=robot[a:b], kind=kind[a:b],
                    value=value[a:b], swarm=window["swarm"])  # fmt: skip
    batch = _Captured().tick_batch(**window)
    got = [(t, c, tick, bytes(d), e) for row in batch for t, c, tick, d, e in row]
    assert got == rec.kept
    for topic, cls, _, data, _ in got:  # and protobuf reads them back
        assert cls.FromString(data).SerializeToString(deterministic=True) == data, topic


@SETTINGS
@given(
    ticks=st.integers(1, 5),
    first=st.sampled_from([0, 127, 16384]),
    data=st.data(),
)
def test_messages_and_samples_batches_are_the_per_tick_methods(ticks: int, first: int,
                                                               data: Any) -> None:  # fmt: skip
    strings = ("robot/0", "robot/1", "robot/2", "teacher/dp", "teacher/oracle", "", "move",
               "move_home", "move,move_home")  # fmt: skip
    robots, teachers = 3, 2
    counts = data.draw(st.lists(st.integers(0, 4), min_size=ticks, max_size=ticks))
    m = sum(counts)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    kind = np.array(data.draw(st.lists(st.integers(0, 2), min_size=m, max_size=m)), np.int64)
    robot = np.array(data.draw(st.lists(st.integers(0, robots - 1), min_size=m, max_size=m)))
    teacher = np.array(data.draw(st.lists(st.integers(0, teachers - 1), min_size=m, max_size=m)))
    node = np.array(data.draw(st.lists(st.integers(0, 3), min_size=m, max_size=m)))
    number = lambda: np.array(data.draw(st.lists(st.integers(0, 300), min_size=m, max_size=m)))  # noqa: E731
    entries, samples = number(), number()
    accepted = np.array(data.draw(st.lists(st.integers(0, 1), min_size=m, max_size=m)))
    expected, epsilon = data.draw(_floats(m)), data.draw(_floats(m))
    sender = np.where(kind == 1, robots + teacher, robot)
    receiver = np.where(kind == 1, robot, robots + teacher)
    zeros = np.zeros(m, np.int64)
    tick_of = np.arange(first, first + ticks, dtype=np.int64)
    rec = _Captured()
    for k in range(ticks):
        a, b = start[k], start[k + 1]
        rec.messages(
            int(tick_of[k]), episode=3, kind=kind[a:b],
            sender=[strings[i] for i in sender[a:b]], receiver=[strings[i] for i in receiver[a:b]],
            entries=entries[a:b], corrupted=zeros[a:b], dropped=zeros[a:b],
            expected_reward=expected[a:b], epsilon=epsilon[a:b], samples=samples[a:b],
            accepted=accepted[a:b].astype(bool), node=[strings[5 + i] for i in node[a:b]],
            swarm=1,
        )  # fmt: skip
    batch = _Captured().messages_batch(
        tick_of, episode=3, swarm=1, start=start,
        columns=(kind, sender, receiver, entries, zeros, zeros, expected, epsilon, samples,
                 accepted, 5 + node),
        strings=strings,
    )  # fmt: skip
    got = [(t, c, tick, bytes(d), e) for t, c, tick, d, e in (x for x in batch if x is not None)]
    assert got == rec.kept
    # samples: a few batches of rows of one log
    rows = data.draw(st.integers(1, 8))
    log = (
        np.array(data.draw(st.lists(st.integers(0, robots - 1), min_size=rows, max_size=rows)),
                 np.int32),
        np.arange(rows, dtype=np.int64) * 1000,
        np.arange(rows, dtype=np.int32), -np.arange(rows, dtype=np.int32),
        data.draw(_floats(rows)), np.arange(rows) % 2 == 0,
    )  # fmt: skip
    pick = st.tuples(st.integers(0, ticks - 1), st.sampled_from(["dp", "o"]), st.integers(1, rows))
    picks = data.draw(st.lists(pick, min_size=0, max_size=4))
    picks.sort(key=lambda p: p[0])
    batches = [(k, name, np.arange(size)) for k, name, size in picks]
    rec = _Captured()
    for k, name, part in batches:
        rec.samples(int(tick_of[k]), episode=3, teacher=name, robot=log[0][part],
                    sample_tick=log[1][part], src=log[2][part], dst=log[3][part],
                    cost=log[4][part], failed=log[5][part], swarm=1)  # fmt: skip
    encoded = _Captured().samples_batch(tick_of, episode=3, swarm=1, batches=batches, columns=log)
    got = [(t, c, tick, bytes(d), e) for t, c, tick, d, e in encoded]
    assert got == rec.kept


@settings(max_examples=15, deadline=None)
@given(sizes=st.lists(st.integers(0, 3000), min_size=1, max_size=60), chunk=st.integers(50, 4000))
def test_emit_batch_writes_the_file_of_one_by_one(sizes: list[int], chunk: int) -> None:
    """Chunks cut at the same records, new channels registered before their first message."""
    topics = [("/swarm/state", S.SwarmState), ("/rewards", S.RewardEvents), ("/log", S.Log)]
    entries = [
        (topics[i % 3][0], topics[i % 3][1], i // 2, bytes([i % 251]) * size, i // 20)
        for i, size in enumerate(sizes)
    ]

    def written(batch: bool) -> bytes:
        out = io.BytesIO()
        rec = Recorder(out, dt_ns=1000, chunk_size=chunk)
        if batch:
            rec.emit_batch(entries)
        else:
            for entry in entries:
                rec._emit(*entry)
        rec.close()
        return out.getvalue()

    assert written(True) == written(False)
