"""Artifacts: teacher -> deterministic .npz bytes -> an equal teacher."""

from __future__ import annotations

import io
import subprocess
import sys
import time
import zipfile

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from lifecycle_helpers import (
    HERE,
    dp_teacher,
    oracle_teacher,
    random_samples,
    sha,
    world_and_map,
)

from edlc.teachers.artifacts import (
    ArtifactError,
    coerce_artifact,
    read_state,
    teacher_from_artifact,
    teacher_to_artifact,
    write_state,
)
from edlc.teachers.base import scalar
from edlc.teachers.braggart import BraggartTeacher


def assert_same_state(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for key in a:
        x, y = np.asarray(a[key]), np.asarray(b[key])
        assert x.dtype == y.dtype, key
        assert x.shape == y.shape, key
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), key


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 50), episodes=st.integers(0, 3), pending=st.integers(0, 20))
def test_dp_round_trip_gives_equal_state_and_plan(seed, episodes, pending):
    teacher = dp_teacher(seed, episodes=episodes, pending=pending)
    data, meta = teacher_to_artifact(teacher)
    back = teacher_from_artifact(data, meta)
    assert type(back) is type(teacher)
    assert_same_state(teacher.state_dict(), back.state_dict())
    assert back.plan().digest() == teacher.plan().digest()
    assert back.model == teacher.model
    assert back.epsilon == teacher.epsilon
    assert meta["kind"] == "dp" and meta["digest"] == sha(data) and meta["size"] == len(data)
    assert meta["model_digest"] == teacher.model.digest()
    # the restored teacher goes on learning exactly as the original does
    world, _ = world_and_map(seed)
    batch = random_samples(world, np.random.default_rng(seed), 30)
    for t in (teacher, back):
        t.learn(batch)
        t.begin_episode(episodes + 1)
    assert back.plan().digest() == teacher.plan().digest()
    assert back.epsilon == teacher.epsilon


def test_oracle_and_braggart_round_trip():
    _, model = world_and_map(3)
    for teacher in (oracle_teacher(3), BraggartTeacher(model, promise=2.5, name="brag")):
        data, meta = teacher_to_artifact(teacher)
        back = teacher_from_artifact(data, meta)
        assert type(back) is type(teacher)
        assert_same_state(teacher.state_dict(), back.state_dict())
        assert back.plan().digest() == teacher.plan().digest()
    assert back.plan().expected_reward == teacher.plan().expected_reward


def test_same_teacher_gives_same_bytes_whatever_the_clock(monkeypatch):
    first, _ = teacher_to_artifact(dp_teacher(1, episodes=2, pending=5))
    # zipfile (and so np.savez) stamps entries with time.localtime(): move the clock on 3 years
    later = time.localtime(time.time() + 3 * 365 * 86400)
    monkeypatch.setattr(time, "localtime", lambda *a: later)
    second, _ = teacher_to_artifact(dp_teacher(1, episodes=2, pending=5))
    assert first == second
    with zipfile.ZipFile(io.BytesIO(first)) as archive:
        infos = archive.infolist()
        assert [i.filename for i in infos] == sorted(i.filename for i in infos)
        assert {i.date_time for i in infos} == {(1980, 1, 1, 0, 0, 0)}
        assert {i.compress_type for i in infos} == {zipfile.ZIP_STORED}


def test_same_bytes_in_another_process():
    code = (
        f"import sys; sys.path.insert(0, {str(HERE)!r})\n"
        "from lifecycle_helpers import dp_teacher\n"
        "from edlc.teachers.artifacts import teacher_to_artifact\n"
        "sys.stdout.buffer.write(teacher_to_artifact(dp_teacher(2, episodes=1, pending=3))[0])\n"
    )
    there = subprocess.run([sys.executable, "-c", code], capture_output=True, check=True).stdout
    here, _ = teacher_to_artifact(dp_teacher(2, episodes=1, pending=3))
    assert there == here


def test_artifact_is_a_plain_npz():
    teacher = dp_teacher(4, episodes=1)
    data, _ = teacher_to_artifact(teacher)
    with np.load(io.BytesIO(data), allow_pickle=False) as archive:
        assert_same_state(teacher.state_dict(), {k: archive[k] for k in archive.files})


arrays = hnp.arrays(
    dtype=st.sampled_from([np.float64, np.int32, np.int64, np.bool_, np.dtype("<U5")]),
    shape=hnp.array_shapes(min_dims=0, max_dims=2, max_side=4),
)
keys = st.text(st.sampled_from("abc.xyz_"), min_size=1, max_size=6)


@settings(max_examples=40, deadline=None)
@given(st.dictionaries(keys, arrays, max_size=5))
def test_write_state_round_trips_and_is_deterministic(state):
    data = write_state(state)
    assert write_state(dict(reversed(list(state.items())))) == data  # key order does not matter
    assert_same_state(state, read_state(data))


def test_bad_artifacts_are_refused_with_one_line():
    with pytest.raises(ArtifactError, match="not a teacher artifact"):
        teacher_from_artifact(b"not a zip file")
    with pytest.raises(ArtifactError, match="unknown teacher kind 'martian'"):
        teacher_from_artifact(write_state({"kind": "martian", "name": "m"}))
    with pytest.raises(ArtifactError, match="no 'kind'"):
        teacher_from_artifact(write_state({"name": "m"}))
    with pytest.raises(ArtifactError, match="plain array"):
        write_state({"x": np.array([object()], dtype=object)})
    data, meta = teacher_to_artifact(dp_teacher(0))
    with pytest.raises(ArtifactError, match="digest"):
        teacher_from_artifact(data, {**meta, "digest": "0" * 64})
    with pytest.raises(ArtifactError, match="says 'oracle'"):
        teacher_from_artifact(data, {"kind": "oracle"})
    broken = write_state({k: v for k, v in dp_teacher(0).state_dict().items() if k != "epsilon"})
    with pytest.raises(Exception, match="epsilon") as info:
        teacher_from_artifact(broken)
    assert "\n" not in str(info.value)


def test_coerce_artifact_recomputes_the_description():
    teacher = dp_teacher(5)
    data, meta = teacher_to_artifact(teacher)
    for source in (teacher, data, (data, {"kind": "dp", "note": "kept"})):
        got_data, got = coerce_artifact(source)
        assert got_data == data
        assert got["digest"] == meta["digest"] and got["kind"] == "dp"
        assert got["teacher_name"] == "dp"
    assert coerce_artifact((data, {"note": "kept"}))[1]["note"] == "kept"
    with pytest.raises(ArtifactError):
        coerce_artifact(42)
    assert scalar(read_state(data)["kind"]) == "dp"
