"""Sample batches and the swarm's per-robot sample buffers."""

import numpy as np
import pytest

from edlc.errors import EdlcError
from edlc.sim.rescue.arrays import SampleBuffer
from edlc.sim.rescue.samples import Samples, SamplesError


def test_build_broadcasts_and_casts():
    s = Samples.build([1, 2], [2, 3], [5.0, 6.0], failed=[False, True], robot=7, tick=3)
    assert len(s) == 2 and s.n_failed == 1
    assert s.src.dtype == np.int32 and s.tick.dtype == np.int64 and s.failed.dtype == np.bool_
    assert s.robot.tolist() == [7, 7] and s.tick.tolist() == [3, 3]


def test_mismatched_lengths_raise():
    with pytest.raises(SamplesError, match="dst") as info:
        Samples(
            np.array([1, 2]),
            np.array([1]),
            np.array([1.0, 2.0]),
            np.zeros(2, bool),
            np.zeros(2),
            np.zeros(2),
        )
    assert isinstance(info.value, EdlcError)


def test_concat_select_and_arrays_round_trip():
    a = Samples.build([0], [1], [1.0], robot=0, tick=0)
    b = Samples.build([1, 2], [2, 0], [2.0, 3.0], robot=1, tick=1)
    both = Samples.concat([a, b])
    assert both.src.tolist() == [0, 1, 2]
    assert both.select(both.robot == 1) == b
    assert Samples.from_arrays(both.to_arrays("p."), "p.") == both
    assert len(Samples.concat([])) == 0 and Samples.empty() == Samples.concat([])
    with pytest.raises(SamplesError):
        Samples.from_arrays({}, "p.")


def test_sample_buffer_takes_robots_in_order() -> None:
    buf = SampleBuffer(3, capacity=2)
    robots = np.array([0, 1, 2])
    for tick in range(3):  # the third tick grows the buffers
        buf.append(robots, tick, np.full(3, tick), np.full(3, 9), np.ones(3), False, teacher=tick)
    buf.append_one(1, 3, 4, 5, 100.0, True, 7)
    assert buf.pending() == 10 and buf.capacity == 4
    mine, owner = buf.take(np.array([0, 2]))
    assert mine.robot.tolist() == [0, 0, 0, 2, 2, 2]
    assert mine.tick.tolist() == [0, 1, 2, 0, 1, 2] and owner.tolist() == [0, 1, 2, 0, 1, 2]
    assert buf.pending() == 4 and len(buf.take(np.array([0]))[0]) == 0
    rest, owner = buf.take(np.array([1]))
    assert rest.failed.tolist() == [False, False, False, True] and owner.tolist()[-1] == 7
    assert buf.pending() == 0
