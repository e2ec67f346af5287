"""The damaged recordings of issue 26 (``tests/data/repro``): one line each, never a traceback.

Each file gave a traceback before: ``KeyError: 'episode'`` (``edlc info``, an ``/episodes``
channel whose encoding a flipped bit made ``protoBuf``), ``KeyError: 'swarm'`` (``edlc info``, an
``/episodes`` channel encoded ``cbor``) and ``RecordLengthLimitExceeded`` (``edlc replay --verify``
of a file with a copied chunk). The CLI runs as a real process, as a user runs it. The other tests
here check the one place those fixes live: the decode layer's channel check.
"""

from __future__ import annotations

import io
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Channel, Message

from edlc.errors import EdlcError
from edlc.experiment.verify import iter_messages
from edlc.record import read_run
from edlc.record import schemas as S
from edlc.record.decode import decode_tables, topic_schema, unfit_channel
from edlc.record.errors import DamagedRecordingError, IncompleteRecordingWarning
from edlc.testing.fuzz import _record_starts, _rewrite

ROOT = Path(__file__).resolve().parents[2]
REPRO = ROOT / "tests" / "data" / "repro"
STATIC = ROOT / "datasets" / "fixtures" / "static.mcap"
EPISODE_COLUMNS = ["episode", "tick", "swarm", "teacher", "reward"]


def _edlc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "edlc", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        check=False,
    )


def _no_traceback(proc: subprocess.CompletedProcess[str]) -> None:
    assert "Traceback" not in proc.stderr + proc.stdout, proc.stderr
    for line in proc.stderr.splitlines():  # only the CLI's own lines: no Python warning text
        assert line.startswith(("warning: ", "error: ")), proc.stderr


def test_info_of_an_episodes_channel_with_a_flipped_encoding_warns_once() -> None:
    path = REPRO / "episodes-field-missing.mcap"
    proc = _edlc("info", str(path))
    _no_traceback(proc)
    assert proc.returncode == 0
    assert proc.stderr.splitlines() == [
        f"warning: {path}: topic /episodes: damaged channel: all its 2 message(s) are skipped "
        "(its message encoding is 'protoBuf', not 'protobuf' as edlc.EpisodeSummary requires)"
    ]
    assert "episodes  0" in proc.stdout.splitlines()
    assert "episode rewards" not in proc.stdout  # nothing made up from the skipped messages


def test_info_of_a_cbor_episodes_channel_warns_and_names_it() -> None:
    path = REPRO / "episodes-cbor-encoding.mcap"
    proc = _edlc("info", str(path))
    _no_traceback(proc)
    assert proc.returncode == 0
    lines = proc.stderr.splitlines()
    assert len(lines) == 2 and all(line.startswith(f"warning: {path}: ") for line in lines)
    assert "1 damaged chunk(s) skipped" in lines[0]
    assert lines[1].endswith(
        "topic /episodes: damaged channel: its messages are skipped "
        "(its message encoding is 'cbor', not 'protobuf' as edlc.EpisodeSummary requires)"
    )


def test_verify_of_a_file_with_a_copied_chunk_is_one_error_line() -> None:
    path = REPRO / "duplicated-record.mcap"
    proc = _edlc("replay", str(path), "--verify")
    _no_traceback(proc)
    assert proc.returncode == 1
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"error: cannot verify a damaged recording: {path}: ")
    assert "its summary is damaged (RecordLengthLimitExceeded" in lines[0]
    assert "1 duplicated chunk(s) skipped (the first at byte 38361" in lines[0]
    assert lines[0].endswith("`edlc recover` it to a new file first")


def test_a_copied_chunk_is_read_once() -> None:
    path = REPRO / "duplicated-record.mcap"
    with pytest.warns(IncompleteRecordingWarning, match="duplicated chunk"):
        run = read_run(path)
    assert run.complete and run.damaged
    episodes = run.frame("/episodes")
    assert episodes["episode"].tolist() == [1, 2]  # the copy held episode 2 a second time
    assert run.episodes == 2


@pytest.mark.parametrize("name", ["episodes-field-missing.mcap", "episodes-cbor-encoding.mcap"])
def test_an_unfit_episodes_channel_still_has_the_episode_columns(name: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = read_run(REPRO / name)
    with pytest.warns(IncompleteRecordingWarning, match="damaged channel"):
        frame = run.frame("/episodes")
    assert frame.empty
    assert set(EPISODE_COLUMNS) <= set(frame.columns)
    assert run.messages("/episodes") == []  # no raw payloads handed out as messages
    assert run.episodes == 0


def _channel_of(data: bytes, topic: str) -> Channel:
    summary = make_reader(io.BytesIO(data)).get_summary()
    assert summary is not None
    return next(c for c in summary.channels.values() if c.topic == topic)


def test_a_standard_topic_with_another_schema_decodes_to_nothing_of_its_own(tmp_path) -> None:
    data = STATIC.read_bytes()
    summary = make_reader(io.BytesIO(data)).get_summary()
    assert summary is not None
    state_schema = _channel_of(data, "/swarm/state").schema_id
    episodes = _channel_of(data, "/episodes")
    # The /episodes channel re-pointed at the SwarmState schema (a damaged schema id).
    frame, skipped = decode_tables(
        summary.schemas[state_schema],
        "protobuf",
        [Message(episodes.id, 0, 10, 10, b"\x08\x01")],
        10,
        "/episodes",
    )
    assert skipped == 1
    assert frame["default"].empty and set(EPISODE_COLUMNS) <= set(frame["default"].columns)
    assert "robot" not in frame["default"]  # not SwarmState's columns
    why = unfit_channel("/episodes", summary.schemas[state_schema], "protobuf")
    assert why == "its schema is 'edlc.SwarmState', not edlc.EpisodeSummary as the topic requires"
    assert unfit_channel("/episodes", summary.schemas[episodes.schema_id], "protobuf") is None
    assert unfit_channel("/other", summary.schemas[state_schema], "protobuf") is None


def test_topic_schemas() -> None:
    assert topic_schema(S.EPISODES_TOPIC) == "edlc.EpisodeSummary"
    assert topic_schema("/swarm/poses") == topic_schema("/swarm/3/poses") == "foxglove.PointCloud"
    assert topic_schema("/teachers/dp-red/model") == "edlc.TeacherModel"
    assert topic_schema("/log") is None and topic_schema("/swarm/x/poses") is None


def test_a_point_layout_without_x_and_y_is_skipped(tmp_path) -> None:
    done: list[int] = []

    def edit(kind, record, schema):
        if kind == "message" and schema is not None and schema.name == "foxglove.PointCloud":
            cloud = S.PointCloud.FromString(record.data)
            del cloud.fields[:]  # every message: no layout that names x and y
            record.data = cloud.SerializeToString()
            done.append(1)
        return record

    path = tmp_path / "layout.mcap"
    path.write_bytes(_rewrite(STATIC.read_bytes(), edit))
    assert done
    run = read_run(path)
    with pytest.warns(IncompleteRecordingWarning, match=f"{len(done)} damaged message"):
        poses = run.frame("/swarm/poses")
    assert poses.empty and {"tick", "robot", "x", "y"} <= set(poses.columns)


def test_iter_messages_of_a_damaged_chunk_is_one_edlc_error(tmp_path) -> None:
    data = bytearray(STATIC.read_bytes())
    chunk = next(at for at in _record_starts(bytes(data)) if data[at] == 0x06)
    data[chunk + 120] ^= 0xFF  # inside the compressed records: the summary is intact
    path = tmp_path / "chunk.mcap"
    path.write_bytes(bytes(data))
    with pytest.raises(DamagedRecordingError) as caught:
        list(iter_messages(path))
    text = str(caught.value)
    assert isinstance(caught.value, EdlcError) and "\n" not in text
    assert text.startswith(f"{path}: a damaged record stops the reading (")
