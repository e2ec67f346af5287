"""Round trip: what the Recorder writes, read_run gives back as DataFrames (and typed metadata)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from record_synth import DT_NS, write_run

from edlc.record import (
    InvalidRecordError,
    Recorder,
    RecorderClosedError,
    RewardKind,
    UnknownTopicError,
    read_run,
)
from edlc.record import schemas as S


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    path = tmp_path_factory.mktemp("rt") / "run.mcap"
    return path, write_run(path, seed=3)


def _plain(frame: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    out = frame[columns].copy()
    for c in columns:
        if isinstance(out[c].dtype, pd.CategoricalDtype) or out[c].dtype == object:
            out[c] = out[c].astype(str)
    return out.reset_index(drop=True)


def _expect(frame: pd.DataFrame, rows: list[dict]) -> None:
    exp = pd.DataFrame(rows)
    for c in exp.columns:
        if exp[c].dtype == object:
            exp[c] = exp[c].astype(str)
    pd.testing.assert_frame_equal(_plain(frame, list(exp.columns)), exp, check_dtype=False)


TOPICS = [
    "/swarm/state",
    "/swarm/poses",
    "/swarm/1/poses",
    "/rewards",
    "/messages",
    "/episodes",
    "/teachers/dp/model",
    "/xbt/trace",
    "/world/graph",
    "/world/events",
    "/log",
]


@pytest.mark.parametrize("topic", TOPICS)
def test_every_topic_round_trips(recorded: tuple[Path, dict], topic: str) -> None:
    path, exp = recorded
    run = read_run(path)
    assert run.complete and run.warnings == []
    _expect(run.frame(topic), exp[topic])


def test_graph_nodes_table(recorded: tuple[Path, dict]) -> None:
    path, exp = recorded
    _expect(read_run(path).frame("/world/graph", table="nodes"), exp["/world/graph#nodes"])


def test_swarm_state_dtypes_and_shape(recorded: tuple[Path, dict]) -> None:
    frame = read_run(recorded[0]).frame("/swarm/state")
    assert list(frame.columns[:10]) == [
        "tick",
        "episode",
        "swarm",
        "robot",
        "node",
        "target",
        "carrying",
        "teacher",
        "reward",
        "activity",
    ]
    assert frame["tick"].dtype == np.int64 and frame["node"].dtype == np.int32
    assert frame["carrying"].dtype == np.bool_ and frame["reward"].dtype == np.float64
    # Swarm 0 has no positions (NaN), swarm 1 has them.
    assert frame.loc[frame.swarm == 0, "x"].isna().all()
    assert frame.loc[frame.swarm == 1, "x"].notna().all()
    assert isinstance(read_run(recorded[0]).frame("/rewards")["kind"].dtype, pd.CategoricalDtype)


def test_metadata_attachments_and_counts(recorded: tuple[Path, dict]) -> None:
    path, exp = recorded
    run = read_run(path)
    assert run.config == {"scenario": "synthetic", "robots": 4, "episodes": 3, "seed": 3}
    assert run.info.seed == 3 and run.info.dt_ns == DT_NS
    assert run.info.teacher_versions == {"dp": "3", "oracle": "1"}
    assert run.info.design_digest == "sha256:abc" and run.info.versions == {"edlc": "test"}
    assert json.loads(run.metadata["edlc.run"]["config"])["robots"] == 4
    assert run.metadata["edlc.end"]["status"] == "complete"
    assert run.attachments["scenario.toml"].text() == "seed = 3\n"
    assert run.attachments["scenario.toml"].media_type == "application/toml"
    assert set(run.attachments) == {"scenario.toml", "design.json"}
    assert run.ticks == 18 and run.last_tick == 17 and run.episodes == 3
    assert run.duration_ns == 17 * DT_NS
    assert run.topics["/swarm/state"].count == 36
    assert run.topics["/swarm/state"].schema == "edlc.SwarmState"
    assert run.topics["/swarm/poses"].schema == "foxglove.PointCloud"
    assert run.file_counts()["/rewards"] == len({r["tick"] for r in exp["/rewards"]})


def test_topic_and_tick_filters(recorded: tuple[Path, dict]) -> None:
    path, exp = recorded
    run = read_run(path, topics=["/swarm/state", "/episodes"], start=4, end=13)
    frame = run.frame("/swarm/state")
    assert frame["tick"].min() == 4 and frame["tick"].max() == 12
    _expect(frame, [r for r in exp["/swarm/state"] if 4 <= r["tick"] < 13])
    assert run.topics["/rewards"].count == 0 and len(run.frame("/rewards")) == 0
    assert sorted(run.frame("/episodes")["tick"].unique()) == [5, 11]


def test_typed_messages_and_unknown_topic(recorded: tuple[Path, dict]) -> None:
    run = read_run(recorded[0])
    graphs = run.messages("/world/graph")
    assert [g.reason for g in graphs] == ["initial", "damage"]
    assert isinstance(graphs[0], S.GraphSnapshot) and len(graphs[0].node_x) == 8
    with pytest.raises(UnknownTopicError, match="no topic '/nope'"):
        run.frame("/nope")
    with pytest.raises(UnknownTopicError, match="no table"):
        run.frame("/swarm/state", table="nodes")


def test_generic_write_of_any_protobuf_message(tmp_path: Path) -> None:
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

    path = tmp_path / "g.mcap"
    with Recorder(path, dt_ns=10) as rec:
        rec.write("/custom/v", Vector3(x=1.0, y=2.0, z=3.0), tick=4)
        rec.write("/custom/v", Vector3(x=5.0), tick=5)
    frame = read_run(path).frame("/custom/v")
    assert frame["tick"].tolist() == [4, 5] and frame["x"].tolist() == [1.0, 5.0]


def test_invalid_writes_are_rejected(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "bad.mcap", dt_ns=1)
    z = np.zeros(3, dtype=np.int32)
    with pytest.raises(InvalidRecordError, match="target has 2 elements"):
        rec.swarm_state(
            0, episode=0, node=z, target=z[:2], carrying=z, teacher=z, reward=z, activity=z
        )
    with pytest.raises(InvalidRecordError, match="unknown reward kind 'jump'"):
        rec.rewards(0, episode=0, robot=[0], kind=["jump"], value=[1.0])
    with pytest.raises(InvalidRecordError, match=r"codes must be in 0\.\.127"):
        rec.rewards(0, episode=0, robot=[0], kind=[300], value=[1.0])
    with pytest.raises(InvalidRecordError, match="unknown log level"):
        rec.log(0, "x", level="loud")
    with pytest.raises(InvalidRecordError, match="node indices"):
        rec.xbt_trace(0, episode=0, node_ids=["a"], node=[1], agent=[0], status=[0], reward=[0])
    with pytest.raises(InvalidRecordError, match="tick must be >= 0"):
        rec.log(-1, "x")
    assert rec.rewards(0, episode=0, robot=[], kind=[], value=[]) is False
    rec.close()
    rec.close()  # idempotent
    with pytest.raises(RecorderClosedError):
        rec.log(0, "late")
    with pytest.raises(InvalidRecordError, match="dt_ns"):
        Recorder(tmp_path / "b2.mcap", dt_ns=0)


def test_reward_kind_names_and_codes_agree(tmp_path: Path) -> None:
    path = tmp_path / "k.mcap"
    with Recorder(path, dt_ns=1) as rec:
        rec.rewards(1, episode=0, robot=[0, 1], kind=["pickup", RewardKind.FAILURE], value=[1, 2])
    assert read_run(path).frame("/rewards")["kind"].astype(str).tolist() == ["pickup", "failure"]
    assert {k.name: k.value for k in RewardKind} == {
        name.removeprefix("REWARD_KIND_"): v
        for name, v in S.RewardEvents.DESCRIPTOR.fields_by_name[
            "kind"
        ].enum_type.values_by_name.items()
        for v in [v.number]
    }


def test_exception_inside_with_still_leaves_complete_file(tmp_path: Path) -> None:
    path = tmp_path / "abort.mcap"
    with pytest.raises(RuntimeError), Recorder(path, dt_ns=5) as rec:
        rec.log(3, "before")
        raise RuntimeError("boom")
    run = read_run(path)
    assert run.complete and run.metadata["edlc.end"]["status"] == "aborted"
    assert "boom" in run.metadata["edlc.end"]["error"]
    assert run.frame("/log")["message"].tolist() == ["before"]


def test_run_without_messages(tmp_path: Path) -> None:
    path = tmp_path / "empty-run.mcap"
    Recorder(path, dt_ns=7, config={"a": 1}).close()
    run = read_run(path)
    assert run.complete and run.warnings == [] and run.ticks == 0 and run.topics == {}
    assert run.last_tick is None and run.episodes == 0 and run.config == {"a": 1}


def test_a_topic_keeps_its_schema(tmp_path: Path) -> None:
    with Recorder(tmp_path / "s.mcap", dt_ns=1) as rec:
        rec.log(0, "a", topic="/mixed")
        with pytest.raises(InvalidRecordError, match=r"has schema foxglove\.Log"):
            rec.episode_summary(0, episode=0, teacher="dp", reward=1.0, topic="/mixed")
