"""The compiled whole-topic decoder (edlc.record._bulk) against protobuf, on random messages.

Every message type that is recorded (own schemas, foxglove.PointCloud and Log) is generated with
random values: fields missing, empty and packed arrays, negative numbers, extreme integers,
NaN and infinities, unknown fields appended, and now and then a damaged payload. Two checks:

* field by field, ``decode_columns`` gives what ``ParseFromString`` gives (or declines: ``None``,
  and then protobuf must refuse the payload, or the encoding is one it leaves to protobuf);
* the tables of a topic read as a ``MessageBatch`` (the compiled path) equal the tables of the same
  messages read one by one (the protobuf path), damaged ones skipped the same way.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
import pandas as pd
import pytest
from google.protobuf.descriptor import Descriptor, FieldDescriptor
from google.protobuf.message import DecodeError
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.records import Message, Schema

from edlc.record import _bulk
from edlc.record import schemas as S
from edlc.record._columns import Columns, MessageBatch
from edlc.record.decode import decode_tables

CLASSES = [*S.OWN_SCHEMAS.values(), S.PointCloud, S.Log]

_INTS = {
    FieldDescriptor.TYPE_INT32: (-(2**31), 2**31 - 1),
    FieldDescriptor.TYPE_SFIXED32: (-(2**31), 2**31 - 1),
    FieldDescriptor.TYPE_INT64: (-(2**63), 2**63 - 1),
    FieldDescriptor.TYPE_SFIXED64: (-(2**63), 2**63 - 1),
    FieldDescriptor.TYPE_UINT32: (0, 2**32 - 1),
    FieldDescriptor.TYPE_FIXED32: (0, 2**32 - 1),
    FieldDescriptor.TYPE_UINT64: (0, 2**64 - 1),
    FieldDescriptor.TYPE_FIXED64: (0, 2**64 - 1),
}


def _ints(lo: int, hi: int) -> st.SearchStrategy[int]:
    small = st.integers(max(lo, -3), min(hi, 300))  # the values recordings hold, mostly
    return st.one_of(small, small, st.integers(lo, hi), st.sampled_from([lo, hi]))


def _scalar(field: FieldDescriptor, depth: int) -> st.SearchStrategy[Any]:
    t = field.type
    if t in _INTS:
        return _ints(*_INTS[t])
    if t == FieldDescriptor.TYPE_BOOL:
        return st.booleans()
    if t == FieldDescriptor.TYPE_ENUM:
        return _ints(-(2**31), 2**31 - 1)  # proto3 enums are open: unknown codes are kept
    if t == FieldDescriptor.TYPE_DOUBLE:
        return st.floats(allow_nan=True, allow_infinity=True)
    if t == FieldDescriptor.TYPE_FLOAT:
        return st.floats(width=32, allow_nan=True, allow_infinity=True)
    if t == FieldDescriptor.TYPE_STRING:
        return st.text(max_size=6)
    if t == FieldDescriptor.TYPE_BYTES:
        return st.binary(max_size=40)
    assert t == FieldDescriptor.TYPE_MESSAGE
    return _message(field.message_type, depth + 1)


@st.composite
def _message_values(draw: Any, descriptor: Descriptor, depth: int) -> dict[str, Any]:
    values: dict[str, Any] = {}
    n = draw(st.integers(0, 5))  # one length for most arrays of a message (robots)
    for field in descriptor.fields:
        if draw(st.integers(0, 5)) == 0:
            continue  # missing
        if field.is_repeated:
            if depth > 1 and field.type == FieldDescriptor.TYPE_MESSAGE:
                continue
            size = n if draw(st.booleans()) else draw(st.integers(0, 6))
            values[field.name] = draw(st.lists(_scalar(field, depth), min_size=size, max_size=size))
        elif field.type == FieldDescriptor.TYPE_MESSAGE:
            if depth <= 1:
                values[field.name] = draw(_scalar(field, depth))
        else:
            values[field.name] = draw(_scalar(field, depth))
    return values


def _message(descriptor: Descriptor, depth: int) -> st.SearchStrategy[Any]:
    cls = _CLASS_OF[descriptor.full_name]

    def build(values: dict[str, Any]) -> Any:
        msg = cls()
        for name, value in values.items():
            field = descriptor.fields_by_name[name]
            if field.type == FieldDescriptor.TYPE_MESSAGE:
                if field.is_repeated:
                    getattr(msg, name).extend(value)
                else:
                    getattr(msg, name).CopyFrom(value)
            elif field.is_repeated:
                getattr(msg, name).extend(value)
            else:
                setattr(msg, name, value)
        return msg

    return _message_values(descriptor, depth).map(build)


def _classes(descriptor: Descriptor, out: dict[str, Any]) -> None:
    from google.protobuf import message_factory

    out[descriptor.full_name] = message_factory.GetMessageClass(descriptor)
    for field in descriptor.fields:
        if field.message_type is not None and field.message_type.full_name not in out:
            _classes(field.message_type, out)


_CLASS_OF: dict[str, Any] = {}
for _cls in CLASSES:
    _classes(_cls.DESCRIPTOR, _CLASS_OF)


def _varint(v: int) -> bytes:
    v &= (1 << 64) - 1
    out = bytearray()
    while v > 0x7F:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    out.append(v)
    return bytes(out)


@st.composite
def _unknown_field(draw: Any) -> bytes:
    number = draw(st.integers(60, 5000))  # no recorded schema has these
    wire = draw(st.sampled_from([0, 1, 2, 5]))
    tag = _varint(number << 3 | wire)
    if wire == 0:
        return tag + _varint(draw(st.integers(0, 2**64 - 1)))
    if wire == 1:
        return tag + struct.pack("<Q", draw(st.integers(0, 2**64 - 1)))
    if wire == 5:
        return tag + struct.pack("<I", draw(st.integers(0, 2**32 - 1)))
    data = draw(st.binary(max_size=12))
    return tag + _varint(len(data)) + data


@st.composite
def _payload(draw: Any, cls: Any) -> bytes:
    data = draw(_message(cls.DESCRIPTOR, 0)).SerializeToString()
    kind = draw(st.integers(0, 9))
    if kind <= 2:  # unknown fields, before or after the known ones
        extra = b"".join(draw(st.lists(_unknown_field(), min_size=1, max_size=3)))
        data = data + extra if kind else extra + data
    elif kind == 3 and data:  # damaged: cut short
        data = data[: draw(st.integers(0, len(data) - 1))]
    elif kind == 4 and data:  # damaged: one byte changed
        i = draw(st.integers(0, len(data) - 1))
        data = data[:i] + bytes([draw(st.integers(0, 255))]) + data[i + 1 :]
    return data


def _batch(payloads: list[bytes]) -> MessageBatch:
    messages = [
        Message(channel_id=1, log_time=10 * i, data=p, publish_time=10 * i, sequence=i)
        for i, p in enumerate(payloads)
    ]
    return MessageBatch.from_messages(1, messages)


def _same_numbers(got: np.ndarray, want: list[Any]) -> None:
    if got.dtype.kind == "f":
        assert np.array_equal(got, np.array(want, dtype=got.dtype), equal_nan=True)
    else:
        assert got.tolist() == [int(v) if not isinstance(v, bool) else v for v in want]


def _check_columns(columns: Columns, parsed: list[Any], descriptor: Descriptor) -> None:
    for field in descriptor.fields:
        name = field.name
        if field.type == FieldDescriptor.TYPE_MESSAGE:
            if field.is_repeated:
                items = [m for p in parsed for m in getattr(p, name)]
                assert columns.lengths(name).tolist() == [len(getattr(p, name)) for p in parsed]
                _check_columns(columns.items(name), items, field.message_type)
            continue
        if field.is_repeated:
            assert columns.lengths(name).tolist() == [len(getattr(p, name)) for p in parsed]
            want = [v for p in parsed for v in getattr(p, name)]
        else:
            want = [getattr(p, name) for p in parsed]
        if field.type in (FieldDescriptor.TYPE_STRING, FieldDescriptor.TYPE_BYTES):
            assert columns.strings(name).tolist() == want
        elif field.type == FieldDescriptor.TYPE_BOOL:
            assert columns.fields[name].values.tolist() == want
        else:
            _same_numbers(columns.fields[name].values, want)


def _parse(cls: Any, payloads: list[bytes]) -> list[Any] | None:
    try:
        return [cls.FromString(p) for p in payloads]
    except DecodeError:
        return None


SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.DESCRIPTOR.full_name)
@SETTINGS
@given(data=st.data())
def test_the_decoder_reads_what_protobuf_reads(cls: Any, data: Any) -> None:
    payloads = data.draw(st.lists(_payload(cls), max_size=6))
    columns = _bulk.decode_columns(_batch(payloads), cls.DESCRIPTOR)
    parsed = _parse(cls, payloads)
    if columns is None:  # declined: only what protobuf refuses, or merges (a message twice)
        return
    assert parsed is not None, "the decoder read a payload that protobuf refuses"
    _check_columns(columns, parsed, cls.DESCRIPTOR)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.DESCRIPTOR.full_name)
@SETTINGS
@given(data=st.data())
def test_a_batch_gives_the_tables_of_its_messages(cls: Any, data: Any) -> None:
    payloads = data.draw(st.lists(_payload(cls), max_size=6))
    batch = _batch(payloads)
    schema = Schema(id=1, name=cls.DESCRIPTOR.full_name, encoding="protobuf", data=b"")
    fast, fast_skipped = decode_tables(schema, "protobuf", batch, 10)
    slow, slow_skipped = decode_tables(schema, "protobuf", list(batch), 10)
    assert fast_skipped == slow_skipped
    assert fast.keys() == slow.keys()
    for name in slow:
        pd.testing.assert_frame_equal(fast[name], slow[name])


def test_well_formed_messages_take_the_compiled_path() -> None:
    msg = S.SwarmState(tick=7, episode=1, node=[1, -2], target=[3, 4], carrying=[True, False])
    msg.reward.extend([0.5, -1.0])
    msg.teacher.extend([0, -1])
    msg.activity.extend([2, 3])
    columns = _bulk.decode_columns(_batch([msg.SerializeToString()] * 3), S.SwarmState.DESCRIPTOR)
    assert columns is not None
    assert columns.arrays("node", np.int32).tolist() == [1, -2] * 3
    assert columns.scalars("tick", np.int64).tolist() == [7, 7, 7]


def test_a_value_that_does_not_fit_its_column_falls_back_to_protobuf() -> None:
    big = S.EpisodeSummary(episode=2**32 - 1, tick=2**64 - 1, teacher="dp")  # int32 / int64
    ok = S.EpisodeSummary(episode=3, tick=9, teacher="dp")
    batch = _batch([big.SerializeToString(), ok.SerializeToString()])
    schema = Schema(id=1, name="edlc.EpisodeSummary", encoding="protobuf", data=b"")
    fast, skipped = decode_tables(schema, "protobuf", batch, 1)
    slow, slow_skipped = decode_tables(schema, "protobuf", list(batch), 1)
    assert skipped == slow_skipped == 1
    pd.testing.assert_frame_equal(fast["default"], slow["default"])


@pytest.mark.parametrize(
    "payload",
    [
        b"\x08",  # a varint cut off
        b"\x08" + b"\xff" * 10 + b"\x01",  # a varint of 11 bytes
        b"\x0b\x0c",  # a group
        b"\x00\x01",  # field number 0
        b"\x22\x05\x01\x02",  # a packed array longer than the message
        b"\x22\x03\x01\x02\x03",  # 3 bytes of sfixed32
        b"\x08\x01\x0a",  # a length cut off
    ],
)
def test_damaged_payloads_are_left_to_protobuf(payload: bytes) -> None:
    assert _bulk.decode_columns(_batch([payload]), S.SwarmState.DESCRIPTOR) is None


@given(st.lists(st.sampled_from(["dp-a", "dp-b", "orac", "\u00e9tt"]), min_size=17, max_size=80))
@settings(max_examples=30, deadline=None)
def test_many_strings_of_one_length_decode_as_protobuf_reads_them(names: list[str]) -> None:
    payloads = [
        S.EpisodeSummary(episode=i, teacher=t).SerializeToString() for i, t in enumerate(names)
    ]
    columns = _bulk.decode_columns(_batch(payloads), S.EpisodeSummary.DESCRIPTOR)
    assert columns is not None
    assert columns.strings("teacher").tolist() == names


def _small_run(path: Any, compression: str) -> None:
    from edlc.record import Recorder

    rng = np.random.default_rng(1)
    with Recorder(path, dt_ns=10, chunk_size=600, compression=compression, seed=1) as rec:
        for t in range(30):
            rec.swarm_state(t, episode=t // 10, node=rng.integers(0, 9, 4).astype(np.int32),
                            target=np.zeros(4, np.int32), carrying=rng.random(4) < 0.5,
                            teacher=np.full(4, -1, np.int32), reward=rng.normal(size=4),
                            activity=np.ones(4, np.int32))  # fmt: skip
            rec.poses(t, rng.random(4), rng.random(4))
            if t % 7 == 6:
                rec.log(t, f"tick {t}")


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
@pytest.mark.parametrize("window", [(None, None), (5, 17)])
def test_a_bulk_scan_reads_the_messages_mcap_reads(
    tmp_path: Any, compression: str, window: tuple[int | None, int | None]
) -> None:
    from edlc.record.scan import scan

    path = tmp_path / "run.mcap"
    _small_run(path, compression)
    start, end = window
    for topics in (None, {"/swarm/state", "/log"}):
        slow = scan(path, topics, start, end)
        fast = scan(path, topics, start, end, bulk=True)
        assert fast.batches is not None and not fast.messages
        assert fast.stray_messages == slow.stray_messages and not fast.damaged_chunks
        for channel, batch in fast.batches.items():
            want = [m for m in slow.messages if m.channel_id == channel]
            assert list(batch) == want
        assert sum(len(b) for b in fast.batches.values()) == len(slow.messages)
