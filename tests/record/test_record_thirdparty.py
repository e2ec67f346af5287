"""Files are deterministic and decode with mcap-protobuf-support as any MCAP tool would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from record_synth import write_run

from edlc.record import read_run


def test_same_inputs_give_identical_bytes_and_other_seed_differs(tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.mcap", tmp_path / "b.mcap", tmp_path / "c.mcap"
    write_run(a, seed=11)
    write_run(b, seed=11)
    write_run(c, seed=12)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()


def test_identical_bytes_across_processes_and_hash_seeds(tmp_path: Path) -> None:
    here, there = tmp_path / "here.mcap", tmp_path / "there.mcap"
    write_run(here, seed=11)
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
        f"from pathlib import Path; from record_synth import write_run; "
        f"write_run(Path({str(there)!r}), seed=11)"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    subprocess.run([sys.executable, "-c", code], env=env, check=True)
    assert here.read_bytes() == there.read_bytes()


def test_times_are_ticks_times_dt_not_wall_clock(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    write_run(path, seed=1)
    with open(path, "rb") as f:
        reader = make_reader(f)
        stats = reader.get_summary().statistics
        assert stats.message_start_time == 0
        assert stats.message_end_time == 17 * 100_000_000
        for _, _, m in reader.iter_messages(log_time_order=False):
            assert m.log_time == m.publish_time and m.log_time % 100_000_000 == 0
        assert all(a.create_time == 0 and a.log_time == 0 for a in reader.iter_attachments())


@pytest.fixture(scope="module")
def decoded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    path = tmp_path_factory.mktemp("tp") / "run.mcap"
    write_run(path, seed=5)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        out = list(reader.iter_decoded_messages(log_time_order=False))
    return path, out


def test_every_message_decodes_with_the_mcap_protobuf_factory(decoded: tuple[Path, list]) -> None:
    path, out = decoded
    run = read_run(path)
    assert len(out) == sum(i.count for i in run.topics.values())
    by_topic: dict[str, list] = {}
    for schema, channel, _message, msg in out:
        assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
        assert msg.DESCRIPTOR.full_name == schema.name
        by_topic.setdefault(channel.topic, []).append(msg)
    # The third-party classes (built from the stored FileDescriptorSets) carry the same data
    # as our generated classes.
    for topic, msgs in by_topic.items():
        ours = run.messages(topic)
        assert [m.SerializeToString() for m in msgs] == [m.SerializeToString() for m in ours]
    state = by_topic["/swarm/state"][0]
    frame = run.frame("/swarm/state")
    first = frame[(frame.tick == state.tick) & (frame.swarm == state.swarm)]
    assert list(state.node) == first["node"].tolist()
    assert list(state.carrying) == first["carrying"].tolist()


def test_foxglove_topics_decode_as_foxglove_types(decoded: tuple[Path, list]) -> None:
    _, out = decoded
    names = {c.topic: s.name for s, c, _, _ in out}
    assert names["/swarm/poses"] == "foxglove.PointCloud" == names["/swarm/1/poses"]
    assert names["/log"] == "foxglove.Log"
    cloud = next(m for _, c, _, m in out if c.topic == "/swarm/poses")
    typed = PointCloud.FromString(cloud.SerializeToString())
    assert typed.frame_id == "world" and typed.point_stride == 12
    assert [f.name for f in typed.fields] == ["x", "y", "z"]
    assert len(typed.data) == 12 * 4  # 4 robots
    log = next(m for _, c, _, m in out if c.topic == "/log")
    assert Log.FromString(log.SerializeToString()).level == Log.INFO


def test_stored_schemas_are_complete_file_descriptor_sets(decoded: tuple[Path, list]) -> None:
    seen = set()
    for schema, _, _, _ in decoded[1]:
        if schema.id in seen:
            continue
        seen.add(schema.id)
        fds = FileDescriptorSet.FromString(schema.data)
        names = {f.name for f in fds.file}
        for f in fds.file:
            assert set(f.dependency) <= names, (schema.name, f.name)
    assert len(seen) == 10


def test_generated_modules_import_without_warnings() -> None:
    code = (
        "import edlc.record.proto.world_pb2, edlc.record.proto.swarm_pb2, "
        "edlc.record.proto.teachers_pb2, edlc.record.proto.xbt_pb2, edlc.record"
    )
    proc = subprocess.run(
        [sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
