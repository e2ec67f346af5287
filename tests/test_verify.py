"""Verified replay (edlc.experiment.verify): re-simulate a recording and compare every message."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from edlc.errors import EdlcError
from edlc.experiment import RunConfig, run
from edlc.experiment.verify import first_difference, verify_run
from edlc.lifecycle.bootstrap import initial_teacher
from edlc.lifecycle.registry import Registry
from edlc.record.proto.swarm_pb2 import SwarmState
from edlc.sim.scenario import load_scenario

SMALL = {"episodes": 2, "ticks": 30, "seed": 4}


@pytest.fixture(scope="module")
def fresh(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("verify") / "run.mcap"
    run(RunConfig(scenario=load_scenario("small", SMALL), teachers=("dp",)), path)
    return path


def test_a_fresh_run_verifies(fresh):
    result = verify_run(fresh)
    assert result.ok and result.difference is None
    assert result.ticks == 60
    assert result.messages > 60 * 2  # at least state and poses per tick


def copy_with(src: Path, dst: Path, change=None) -> int:
    """Copy an MCAP file record by record (schemas, channels, messages in file order, metadata,
    attachments); ``change(topic, log_time, data)`` may return new bytes for a message, or
    ``False`` to leave it out.

    Returns the number of messages changed or left out.
    """
    changed = 0
    with open(src, "rb") as f_in, open(dst, "wb") as f_out:
        reader = make_reader(f_in)
        header = reader.get_header()
        writer = Writer(f_out)
        writer.start(header.profile, header.library)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema is not None and schema.id not in schema_ids:
                schema_ids[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channel_ids:
                channel_ids[channel.id] = writer.register_channel(
                    channel.topic,
                    channel.message_encoding,
                    schema_ids.get(channel.schema_id, 0),
                    dict(channel.metadata),
                )
            data = message.data
            if change is not None:
                new = change(channel.topic, message.log_time, data)
                if new is False:
                    changed += 1
                    continue
                if new is not None:
                    data, changed = new, changed + 1
            writer.add_message(
                channel_ids[channel.id],
                message.log_time,
                data,
                message.publish_time,
                message.sequence,
            )
        for a in reader.iter_attachments():
            writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        for m in reader.iter_metadata():
            writer.add_metadata(m.name, dict(m.metadata))
        writer.finish()
    return changed


def test_an_exact_copy_still_verifies(fresh, tmp_path):
    copy = tmp_path / "copy.mcap"
    assert copy_with(fresh, copy) == 0
    assert verify_run(copy).ok


def test_an_altered_message_is_found_at_its_tick_topic_field_and_robot(fresh, tmp_path):
    dt_ns = round(load_scenario("small", SMALL).dt * 1e9)
    tick = 37

    def alter(topic, log_time, data):
        if topic != "/swarm/state" or log_time != tick * dt_ns:
            return None
        msg = SwarmState()
        msg.ParseFromString(data)
        assert msg.tick == tick
        msg.node[3] = (msg.node[3] + 1) % 30
        return msg.SerializeToString()

    altered = tmp_path / "altered.mcap"
    assert copy_with(fresh, altered, alter) == 1
    result = verify_run(altered)
    assert not result.ok
    d = result.difference
    assert (d.tick, d.topic, d.field, d.robot) == (tick, "/swarm/state", "node", 3)
    assert d.describe().startswith(f"tick {tick}, /swarm/state, field node, robot 3: ")
    assert result.ticks == tick  # every tick before it matched


def test_a_missing_message_is_reported_as_an_order_difference(fresh, tmp_path):
    dt_ns = round(load_scenario("small", SMALL).dt * 1e9)

    def drop(topic, log_time, data):
        return False if topic == "/swarm/poses" and log_time == 12 * dt_ns else None

    gap = tmp_path / "gap.mcap"
    assert copy_with(fresh, gap, drop) == 1
    d = verify_run(gap).difference
    assert d is not None and (d.tick, d.field, d.robot) == (12, "topic", None)
    assert "message order differs" in d.detail


def test_first_difference_of_a_run_and_its_shorter_twin(fresh, tmp_path):
    dt_ns = round(load_scenario("small", SMALL).dt * 1e9)
    assert first_difference(fresh, fresh.read_bytes(), dt_ns)[0] is None
    shorter = tmp_path / "short.mcap"
    run(
        RunConfig(scenario=load_scenario("small", {**SMALL, "episodes": 1}), teachers=("dp",)),
        shorter,
    )
    diff, compared, ticks = first_difference(fresh, shorter, dt_ns)
    assert diff is not None and diff.field == "topic" and diff.tick == 30
    assert "(end)" in diff.detail and "recording has more" in diff.detail
    assert ticks == 30 and compared > 0  # the first episode is the same in both


def test_a_mixed_noisy_crossover_run_verifies(tmp_path):
    sc = load_scenario(
        "small",
        {
            **SMALL,
            "channel.noise": 0.05,
            "channel.bandwidth": 50,
            "students.crossover": True,
            "students.report_all": True,
        },
    )
    path = tmp_path / "mix.mcap"
    run(RunConfig(scenario=sc, teachers=("oracle", "dp-red", "braggart"), mix=True), path)
    assert verify_run(path).ok


def test_a_registry_teacher_run_verifies_without_the_registry(tmp_path):
    sc = load_scenario("small", SMALL)
    reg = Registry(tmp_path / "registry")
    teacher, _ = initial_teacher("dp", sc)
    reg.register("dp", teacher)
    path = tmp_path / "reg.mcap"
    run(RunConfig(scenario=sc, teachers=("dp@1",)), path, registry=reg)
    shutil.rmtree(tmp_path / "registry")
    assert verify_run(path).ok


def test_an_incomplete_file_is_refused(fresh, tmp_path):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(fresh.read_bytes()[: fresh.stat().st_size // 2])
    with pytest.raises(EdlcError, match="incomplete"):
        verify_run(cut)
