"""``edlc diff``: identical runs, a copy with one altered message, a copy with one message less."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

from mcap.reader import make_reader
from mcap.records import Message
from mcap.writer import Writer
from replay_synth import SynthRun
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.record import read_run
from edlc.record.schemas import RewardEvents
from edlc.replay.diff import diff_runs

runner = CliRunner()


def _copy(src: Path, dst: Path, change: Callable[[str, Message], bytes | None]) -> None:
    """Rewrite ``src`` to ``dst`` record by record; ``change`` returns new data (b"" drops it)."""
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        w = Writer(out)
        w.start(profile="", library="test-copy")
        schema_ids = {
            sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()
        }
        channel_ids = {
            cid: w.register_channel(
                c.topic, c.message_encoding, schema_ids[c.schema_id], c.metadata
            )
            for cid, c in summary.channels.items()
        }
        for m in reader.iter_metadata():
            w.add_metadata(m.name, m.metadata)
        for _, channel, msg in reader.iter_messages(log_time_order=False):
            data = change(channel.topic, msg)
            if data == b"":
                continue
            w.add_message(
                channel_ids[msg.channel_id],
                msg.log_time,
                data or msg.data,
                msg.publish_time,
                msg.sequence,
            )
        w.finish()


def test_identical_runs(synth: SynthRun, synth_twin: SynthRun) -> None:
    total = sum(i.count for i in read_run(synth.path).topics.values())
    r = runner.invoke(app, ["diff", str(synth.path), str(synth_twin.path)])
    assert r.exit_code == 0, r.output
    assert r.stdout == f"identical: {total} messages\n"
    report = diff_runs(synth.path, synth_twin.path)
    assert report.identical and report.messages == (total, total) and report.first is None


def test_a_rewritten_copy_is_identical(synth: SynthRun, tmp_path: Path) -> None:
    copy = tmp_path / "copy.mcap"
    _copy(synth.path, copy, lambda topic, m: None)  # other chunking, same messages
    assert copy.read_bytes() != synth.path.read_bytes()
    r = runner.invoke(app, ["diff", str(synth.path), str(copy), "--json"])
    assert r.exit_code == 0
    assert json.loads(r.stdout)["identical"] is True


def test_one_altered_message(synth: SynthRun, tmp_path: Path) -> None:
    altered = tmp_path / "altered.mcap"

    def change(topic: str, m: Message) -> bytes | None:
        if topic == "/rewards" and m.log_time == 13 * 500_000_000:
            msg = RewardEvents.FromString(m.data)
            msg.value[0] += 1.0
            return msg.SerializeToString()
        return None

    _copy(synth.path, altered, change)
    r = runner.invoke(app, ["diff", str(synth.path), str(altered)])
    assert r.exit_code == 1, r.output
    lines = r.stdout.splitlines()
    assert lines[-1] == "differ: first difference at tick 13 on /rewards"
    row = next(line for line in lines if line.startswith("/rewards"))
    assert row.split() == ["/rewards", "24", "24", "tick", "13", "(message", "13)"]
    assert all(line.split()[-1] == "-" for line in lines[1:-1] if not line.startswith("/rewards"))
    j = json.loads(runner.invoke(app, ["diff", str(synth.path), str(altered), "--json"]).stdout)
    assert j["identical"] is False
    assert j["first_difference"] == {"tick": 13, "topic": "/rewards", "index": 13}
    assert [t["topic"] for t in j["topics"] if not t["identical"]] == ["/rewards"]


def test_one_message_less_and_a_later_change(synth: SynthRun, tmp_path: Path) -> None:
    shorter = tmp_path / "shorter.mcap"

    def change(topic: str, m: Message) -> bytes | None:
        if topic == "/log" and m.log_time == 23 * 500_000_000:
            return b""  # drop the last log line
        if topic == "/swarm/state" and m.log_time == 20 * 500_000_000:
            return m.data[:-1] + bytes([m.data[-1] ^ 1])
        return None

    _copy(synth.path, shorter, change)
    report = diff_runs(synth.path, shorter)
    by_topic = {t.topic: t for t in report.topics}
    assert (by_topic["/log"].count_a, by_topic["/log"].count_b) == (4, 3)
    assert (by_topic["/log"].first_index, by_topic["/log"].first_tick) == (3, 23)
    assert by_topic["/swarm/state"].first_tick == 20
    assert report.first is not None and report.first.topic == "/swarm/state"
    r = runner.invoke(app, ["diff", str(shorter), str(synth.path)])
    assert r.exit_code == 1
    assert r.stdout.splitlines()[-1] == "differ: first difference at tick 20 on /swarm/state"


def test_different_seeds_differ_from_the_start(synth: SynthRun, tmp_path: Path) -> None:
    from replay_synth import write_synthetic_run

    other = write_synthetic_run(tmp_path / "other.mcap", seed=4, swarms=2)
    report = diff_runs(synth.path, other.path)
    assert not report.identical and report.first is not None
    by_topic = {t.topic: t for t in report.topics}
    assert by_topic["/world/graph"].identical  # the same grid and damage in both
    # The first differing tick of the states, found independently from the decoded frames.
    a = read_run(synth.path).frame("/swarm/state")
    b = read_run(other.path).frame("/swarm/state")
    cols = ["node", "target", "carrying", "reward", "activity"]
    same = (a[cols] == b[cols]).all(axis=1)
    assert by_topic["/swarm/state"].first_tick == int(a.tick[~same].min())
    assert report.first.first_tick <= by_topic["/swarm/state"].first_tick


def test_a_missing_topic_counts_as_a_difference(synth: SynthRun, tmp_path: Path) -> None:
    fewer = tmp_path / "fewer.mcap"
    _copy(synth.path, fewer, lambda topic, m: b"" if topic == "/xbt/trace" else None)
    report = diff_runs(synth.path, fewer)
    trace = next(t for t in report.topics if t.topic == "/xbt/trace")
    assert (trace.count_a, trace.count_b, trace.first_tick) == (24, 0, 0)
    shutil.copy(synth.path, tmp_path / "same.mcap")
    assert diff_runs(synth.path, tmp_path / "same.mcap").identical
