"""Damaged recordings: the damaged part is skipped and said, the rest read (issue 17).

Each file here is a stored fixture with one precise piece of damage; before, each gave a traceback
from protobuf, pandas or numpy, or read garbage silently.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.errors import EdlcError
from edlc.lifecycle.registry.model import RegistryCorruptError, VersionInfo
from edlc.record import read_run
from edlc.record import schemas as S
from edlc.record.errors import IncompleteRecordingWarning
from edlc.testing.fuzz import _record_starts, _rewrite

runner = CliRunner()
STATIC = Path(__file__).resolve().parents[2] / "datasets" / "fixtures" / "static.mcap"


def _opcode_offsets(data: bytes, opcode: int) -> list[int]:
    return [at for at in _record_starts(data) if data[at] == opcode]


def _flip(data: bytes, at: int) -> bytes:
    buf = bytearray(data)
    buf[at] ^= 0x10
    return bytes(buf)


def _read_quietly(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = read_run(path)
        frames = {t: run.frame(t) for t in run.topics}
    return run, frames


def test_a_damaged_chunk_is_skipped_and_the_rest_is_read(tmp_path) -> None:
    data = STATIC.read_bytes()
    chunks = _opcode_offsets(data, 0x06)
    assert len(chunks) > 2
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(_flip(data, chunks[1] + 200))
    _, good = _read_quietly(STATIC)
    with pytest.warns(IncompleteRecordingWarning, match="damaged chunk"):
        run = read_run(bad)
    assert run.complete and run.damaged and not run.data_complete
    _, frames = _read_quietly(bad)
    states, all_states = frames["/swarm/state"], good["/swarm/state"]
    assert 0 < len(states) < len(all_states)  # one chunk's ticks are gone, the others are there
    assert set(states["tick"]) < set(all_states["tick"])
    result = runner.invoke(app, ["info", str(bad)])
    assert result.exit_code == 0
    assert "warning:" in result.stderr and "damaged chunk" in result.stderr


def test_a_damaged_attachment_is_left_out_and_named(tmp_path) -> None:
    data = STATIC.read_bytes()
    at = _opcode_offsets(data, 0x09)[0]
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(_flip(data, at + 60))
    with pytest.warns(IncompleteRecordingWarning, match="damaged attachment"):
        run = read_run(bad)
    assert len(run.attachments) == len(read_run(STATIC).attachments) - 1


def _edited(tmp_path: Path, topic: str, change) -> Path:
    """The fixture re-written (valid CRCs) with the first message of ``topic`` changed."""
    done = []

    def edit(kind, record, schema):
        if kind == "message" and not done and schema is not None:
            names = {
                c.id: c.topic for c in make_reader(io.BytesIO(data)).get_summary().channels.values()
            }
            if names[record.channel_id] == topic:
                done.append(1)
                return change(record)
        return record

    data = STATIC.read_bytes()
    out = tmp_path / "edited.mcap"
    out.write_bytes(_rewrite(data, edit))
    assert done
    return out


def test_a_message_whose_arrays_disagree_is_skipped(tmp_path) -> None:
    def cut(record):
        msg = S.SwarmState.FromString(record.data)
        del msg.node[1:]
        record.data = msg.SerializeToString()
        return record

    path = _edited(tmp_path, "/swarm/state", cut)
    with pytest.warns(IncompleteRecordingWarning, match="1 damaged message"):
        frame = read_run(path).frame("/swarm/state")
    assert len(frame) == len(read_run(STATIC).frame("/swarm/state")) - 8  # one tick of 8 robots


def test_a_log_time_out_of_range_is_skipped(tmp_path) -> None:
    def late(record):
        record.log_time = 2**64 - 1
        return record

    path = _edited(tmp_path, "/rewards", late)
    with pytest.warns(IncompleteRecordingWarning, match="log time out of range"):
        run = read_run(path)
    assert run.last_tick == read_run(STATIC).last_tick


def test_a_payload_that_does_not_parse_is_skipped(tmp_path) -> None:
    def garbage(record):
        record.data = b"\xff" * 7
        return record

    path = _edited(tmp_path, "/episodes", garbage)
    with pytest.warns(IncompleteRecordingWarning, match="damaged message"):
        frame = read_run(path).frame("/episodes")
    assert len(frame) == len(read_run(STATIC).frame("/episodes")) - 1


def test_a_damaged_schema_is_an_error_naming_the_topic(tmp_path) -> None:
    from mcap.records import Schema

    def edit(kind, record, schema):
        if kind == "schema" and record.name == "foxglove.Log":
            return record
        if kind == "schema" and record.name == "edlc.SwarmState":
            # not one of ours any more: decoded from its (damaged) descriptors
            return Schema(id=record.id, name="other.State", encoding="protobuf", data=b"\x0a\xff")
        return record

    path = tmp_path / "schema.mcap"
    path.write_bytes(_rewrite(STATIC.read_bytes(), edit))
    run = read_run(path)
    with pytest.raises(EdlcError, match=r"/swarm/state.*damaged"):
        run.frame("/swarm/state")
    result = runner.invoke(app, ["info", str(path)])
    assert result.exit_code in (0, 1) and "Traceback" not in result.output


def test_recover_refuses_a_damaged_run_record_and_writes_nothing(tmp_path) -> None:
    from mcap.records import Metadata

    def edit(kind, record, schema):
        if kind == "metadata" and record.name == "edlc.run":
            return Metadata(name=record.name, metadata={**record.metadata, "config": "[1]"})
        return record

    path = tmp_path / "meta.mcap"
    path.write_bytes(_rewrite(STATIC.read_bytes(), edit))
    out = tmp_path / "fixed.mcap"
    result = runner.invoke(app, ["recover", str(path), "-o", str(out)])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [
        f"error: {path}: cannot recover: edlc.run metadata: config: not a JSON object; "
        "nothing written"
    ]
    assert not out.exists() and not list(tmp_path.glob(".fixed*"))


def test_recover_of_a_file_cut_at_a_record_boundary_says_nothing_written_was_lost(tmp_path) -> None:
    data = STATIC.read_bytes()
    cut = _opcode_offsets(data, 0x06)[3]  # just before the 4th chunk: a kill right at a flush
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[:cut])
    result = runner.invoke(app, ["recover", str(path), "-o", str(tmp_path / "r.mcap")])
    assert result.exit_code == 0, result.output
    assert "lost: 0 bytes" not in result.output
    assert "nothing lost that was written" in result.output


def test_a_sweep_nested_too_deep_is_one_line(tmp_path) -> None:
    spec = tmp_path / "deep.toml"
    spec.write_text(
        'description = "x"\n[grid]\nseed = [0]\n[overrides]\nx = ' + "[" * 5000 + "]" * 5000
    )
    result = runner.invoke(app, ["sweep", str(spec), "--dry-run"])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == ["error: deep.toml: invalid TOML: nested too deeply"]


@pytest.mark.parametrize(
    ("field", "value"), [("version", "3"), ("version", True), ("version", 3.0), ("name", 7)]
)
def test_registry_manifests_are_strict(field, value) -> None:
    good = {"name": "dp", "version": 3, "kind": "dp", "digest": "abc"}
    assert VersionInfo.from_manifest(good).version == 3
    with pytest.raises(RegistryCorruptError, match=field):
        VersionInfo.from_manifest({**good, field: value})


def test_every_stored_fixture_still_reads_without_warnings() -> None:
    for path in sorted(STATIC.parent.glob("*.mcap")):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            run = read_run(path)
            for topic in run.topics:
                run.frame(topic)
        assert run.complete and not run.damaged and not run.warnings, path
    assert np.all(read_run(STATIC).tick_values >= 0)
