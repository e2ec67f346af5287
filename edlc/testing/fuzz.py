"""Mutation fuzzing of recorded runs and of user inputs (``tests/fuzz/``, ``benchmarks/fuzz.py``).

The rule under test: **any** file or input gives an :class:`~edlc.errors.EdlcError` (which the CLI
prints as one ``error:`` line) or a result, never another exception, and within a time bound.

* :func:`mutate_mcap` makes a damaged MCAP file from a good one: truncation, bit flips, random
  bytes, zeroed ranges, edited record lengths (container damage, which CRCs may catch), records
  copied or moved to another place in the file, and re-written valid containers whose content is
  bad: payload bit flips, protobuf-aware edits (extreme scalars, repeated fields cut short, a
  cleared point layout), fields dropped from encoded messages, channels with another message
  encoding, damaged schemas and ``edlc.run`` metadata (which no CRC covers).
  :func:`exercise_run` reads a file the way users do (``read_run``, every topic's frames, what
  ``edlc info`` prints, the messages ``edlc replay --verify`` compares, the replay's views).
* :func:`mutate_input` makes a malformed scenario, XBT design or sweep file from a good one
  (values of the wrong type, out of range, non-finite, huge, deep nesting, unknown keys, byte
  damage); :func:`exercise_input` loads and checks it as ``edlc simulate``, ``edlc xbt check`` and
  ``edlc sweep --dry-run`` do.

Mutations are drawn from a :class:`numpy.random.Generator`, so a case is reproduced by its seed.
"""

from __future__ import annotations

import contextlib
import io
import json
import struct
import tomllib
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

__all__ = [
    "INPUT_KINDS",
    "MCAP_MUTATIONS",
    "exercise_input",
    "exercise_run",
    "mutate_input",
    "mutate_mcap",
]

MCAP_MUTATIONS = (
    "truncate",
    "flip",
    "bytes",
    "zero",
    "record_length",
    "payload_flip",
    "field_edit",
    "schema",
    "metadata",
    "field_drop",
    "encoding",
    "duplicate",
    "move",
)
"""The kinds of damage :func:`mutate_mcap` makes."""

_FIRST_KINDS = 9
"""The kinds of the first fuzz suite (``truncate`` .. ``metadata``): a seed that draws one of them
makes the same file as before the later kinds were added."""

INPUT_KINDS = ("scenario", "xbt", "sweep")
"""The kinds of input :func:`mutate_input` makes."""

_EXTREME_INTS = (0, -1, 1, 2**31 - 1, 2**31, 2**32, 2**53 + 1, 2**63 - 1)
_EXTREME_VALUES: tuple[Any, ...] = (
    *_EXTREME_INTS,
    10**13,
    -(10**13),
    0.5,
    -0.5,
    1e308,
    float("nan"),
    float("inf"),
    float("-inf"),
    True,
    False,
    "",
    "3",
    "x" * 300,
    [],
    [1, 2],
    {},
    {"a": 1},
)


# -- MCAP files -----------------------------------------------------------------------------------
def _record_starts(data: bytes) -> list[int]:
    """Offsets of the top-level records (opcode, u64 length, body), after the magic."""
    starts, at = [], 8
    while at + 9 <= len(data):
        starts.append(at)
        (length,) = struct.unpack_from("<Q", data, at + 1)
        if length > len(data):
            break
        at += 9 + length
    return starts


def _rewrite(
    data: bytes,
    edit: Callable[[str, Any, Any], Any],
    *,
    channel_edit: Callable[[Any], Any] | None = None,
    reorder: Callable[[list[Any]], list[Any]] | None = None,
) -> bytes:
    """Re-write a valid MCAP file record by record with ``edit`` applied (CRCs made valid).

    ``edit(kind, record, context)`` returns the record to write (``kind``: ``schema``,
    ``metadata``, ``message``); ``channel_edit(channel)`` the channel to register, and
    ``reorder(messages)`` the ``(schema, message)`` pairs in the order to write them.
    """
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    reader = make_reader(io.BytesIO(data))
    summary = reader.get_summary()
    out = io.BytesIO()
    writer = Writer(out, compression=CompressionType.ZSTD)
    writer.start(profile="", library="edlc-fuzz")
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    assert summary is not None
    for sid, stored in sorted(summary.schemas.items()):
        schema = edit("schema", stored, None)
        schemas[sid] = writer.register_schema(schema.name, schema.encoding, schema.data)
    for cid, stored_channel in sorted(summary.channels.items()):
        channel = channel_edit(stored_channel) if channel_edit is not None else stored_channel
        channels[cid] = writer.register_channel(
            channel.topic, channel.message_encoding, schemas.get(channel.schema_id, 0)
        )
    for meta in reader.iter_metadata():
        meta = edit("metadata", meta, None)
        writer.add_metadata(meta.name, dict(meta.metadata))
    for att in reader.iter_attachments():
        writer.add_attachment(att.log_time, att.create_time, att.name, att.media_type, att.data)
    pairs = [(s, m) for s, _, m in reader.iter_messages(log_time_order=False)]
    if reorder is not None:
        pairs = reorder(pairs)
    for message_schema, stored_message in pairs:
        message = edit("message", stored_message, message_schema)
        writer.add_message(
            channels[message.channel_id],
            message.log_time,
            message.data,
            message.publish_time,
            message.sequence,
        )
    writer.finish()
    return out.getvalue()


def _flip_bits(raw: bytes, rng: np.random.Generator, count: int) -> bytes:
    if not raw:
        return raw
    buf = bytearray(raw)
    for _ in range(count):
        i = int(rng.integers(len(buf)))
        buf[i] ^= 1 << int(rng.integers(8))
    return bytes(buf)


def _field_edit(payload: bytes, schema: Any, rng: np.random.Generator) -> bytes:
    """A protobuf-aware edit: parse, change one field to an extreme or cut value, serialise."""
    from edlc.record import schemas as S

    cls = S.OWN_SCHEMAS.get(schema.name) if schema is not None else None
    if cls is None and schema is not None and schema.name == "foxglove.PointCloud":
        cls = S.PointCloud
    if cls is None:
        return _flip_bits(payload, rng, 1)
    try:
        message = cls.FromString(payload)
    except Exception:
        return payload
    fields = list(message.DESCRIPTOR.fields)
    field = fields[int(rng.integers(len(fields)))]
    value = getattr(message, field.name)
    try:
        if field.is_repeated:
            if field.message_type is not None:
                del value[int(rng.integers(len(value) + 1)) :]
            elif len(value):
                del value[int(rng.integers(len(value))) :]
            else:
                value.append("x" if field.type == field.TYPE_STRING else 1)
        elif field.message_type is not None:
            message.ClearField(field.name)
        elif field.type == field.TYPE_STRING:
            setattr(message, field.name, ["", "\x00", "x" * 1000][int(rng.integers(3))])
        elif field.cpp_type in (field.CPPTYPE_DOUBLE, field.CPPTYPE_FLOAT):
            choice = [float("nan"), float("inf"), -1e300, 0.0, -0.0][int(rng.integers(5))]
            setattr(message, field.name, choice)
        elif field.cpp_type == field.CPPTYPE_BOOL:
            setattr(message, field.name, not value)
        else:
            lo, hi = {
                field.CPPTYPE_INT32: (-(2**31), 2**31 - 1),
                field.CPPTYPE_UINT32: (0, 2**32 - 1),
                field.CPPTYPE_INT64: (-(2**63), 2**63 - 1),
                field.CPPTYPE_UINT64: (0, 2**64 - 1),
                field.CPPTYPE_ENUM: (-(2**31), 2**31 - 1),
            }.get(field.cpp_type, (0, 1))
            setattr(message, field.name, [lo, hi, -1 if lo < 0 else 0, 0][int(rng.integers(4))])
    except (TypeError, ValueError):
        return payload
    return bytes(message.SerializeToString())


def _varint(data: bytes, at: int) -> tuple[int, int]:
    """The varint at ``at`` and the offset after it (``IndexError`` past the end)."""
    value, shift = 0, 0
    while True:
        byte = data[at]
        at += 1
        value |= (byte & 0x7F) << shift
        if not byte & 0x80 or shift > 63:
            return value, at
        shift += 7


def _wire_fields(payload: bytes) -> list[tuple[int, bytes]] | None:
    """``(field number, tag and value bytes)`` of each field of an encoded protobuf message.

    ``None`` when ``payload`` is not a protobuf message (a bad tag, a length past the end).
    """
    out, at = [], 0
    try:
        while at < len(payload):
            start = at
            key, at = _varint(payload, at)
            number, wire_type = key >> 3, key & 7
            if wire_type == 0:
                _, at = _varint(payload, at)
            elif wire_type == 1:
                at += 8
            elif wire_type == 2:
                length, at = _varint(payload, at)
                at += length
            elif wire_type == 5:
                at += 4
            else:
                return None
            if number == 0 or at > len(payload):
                return None
            out.append((number, payload[start:at]))
    except IndexError:
        return None
    return out


def _drop_field(payload: bytes, rng: np.random.Generator, number: int | None = None) -> bytes:
    """``payload`` re-encoded with every occurrence of one field left out.

    The field is ``number`` or one drawn from those present; sometimes (a third of the draws)
    the field is dropped inside a sub-message instead (a repeated entry, a point layout field).
    """
    fields = _wire_fields(payload)
    if not fields:
        return payload
    present = sorted({n for n, _ in fields})
    if number is None and rng.random() < 1 / 3:
        nested = [i for i, (_, raw) in enumerate(fields) if raw and raw[0] & 7 == 2]
        if nested:
            i = nested[int(rng.integers(len(nested)))]
            field_number, raw = fields[i]
            tag_end = _varint(raw, 0)[1]
            value_start = _varint(raw, tag_end)[1]
            inner = raw[value_start:]
            if _wire_fields(inner):
                dropped = _drop_field(inner, rng)
                tag = raw[:tag_end]
                fields[i] = (field_number, tag + _varint_bytes(len(dropped)) + dropped)
                return b"".join(raw for _, raw in fields)
    drop = number if number is not None else present[int(rng.integers(len(present)))]
    return b"".join(raw for n, raw in fields if n != drop)


def _varint_bytes(value: int) -> bytes:
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


_ENCODINGS = ("cbor", "json", "protoBuf", "", "ros1", "flatbuffer", "protobuf ", "\x00")
"""Message encodings put on a channel in place of ``protobuf``."""
_SCHEMA_ENCODINGS = ("jsonschema", "", "ros2msg", "protobuf2")


def _moved_records(data: bytes, rng: np.random.Generator, copy: bool) -> bytes:
    """One top-level record copied (``copy``) or moved to another record boundary."""
    starts = _record_starts(data)
    if len(starts) < 2:
        return data
    ends = [*starts[1:], len(data) - len(b"\x89MCAP0\r\n")]
    i = int(rng.integers(len(starts)))
    record = data[starts[i] : ends[i]]
    rest = data if copy else data[: starts[i]] + data[ends[i] :]
    bounds = [at for at in [*starts, ends[-1]] if copy or at <= starts[i]] + [
        at - len(record) for at in [*starts, ends[-1]] if not copy and at >= ends[i]
    ]
    at = bounds[int(rng.integers(len(bounds)))]
    return rest[:at] + record + rest[at:]


def _mutate_later_kind(data: bytes, rng: np.random.Generator, kind: str) -> bytes:
    """A file damaged by one of the kinds after :data:`_FIRST_KINDS` (added in issue 26)."""
    if kind in ("duplicate", "move") and rng.random() < 0.7:  # container level: bytes moved
        return _moved_records(data, rng, copy=kind == "duplicate")
    if kind in ("duplicate", "move"):  # a valid container: a message written twice, or out of order

        def reorder(pairs: list[Any]) -> list[Any]:
            if not pairs:
                return pairs
            i = int(rng.integers(len(pairs)))
            j = int(rng.integers(len(pairs) + 1))
            out = list(pairs)
            if kind == "move":
                pair = out.pop(i)
                j = min(j, len(out))
            else:
                pair = out[i]
            out.insert(j, pair)
            return out

        return _rewrite(data, lambda _k, record, _s: record, reorder=reorder)
    if kind == "encoding":
        from mcap.records import Channel, Schema

        every = rng.random() < 0.2
        chosen = int(rng.integers(1 << 16))
        encoding = _ENCODINGS[int(rng.integers(len(_ENCODINGS)))]
        schema_encoding = _SCHEMA_ENCODINGS[int(rng.integers(len(_SCHEMA_ENCODINGS)))]
        on_schema = rng.random() < 0.25
        count = [0]

        def channel_edit(channel: Any) -> Any:
            count[0] += 1
            if not every and count[0] - 1 != chosen % max(1, _channel_count(data)):
                return channel
            return Channel(
                id=channel.id,
                schema_id=channel.schema_id,
                topic=channel.topic,
                message_encoding=encoding,
                metadata=dict(channel.metadata),
            )

        def schema_edit(record_kind: str, record: Any, _schema: Any) -> Any:
            if record_kind == "schema" and on_schema and record.id % 3 == chosen % 3:
                return Schema(
                    id=record.id, name=record.name, encoding=schema_encoding, data=record.data
                )
            return record

        return _rewrite(data, schema_edit, channel_edit=channel_edit)
    # field_drop: a field left out of some messages, or of every message of one channel
    channel = int(rng.integers(1 << 16)) % max(1, _channel_count(data))
    whole = rng.random() < 0.4
    number = int(rng.integers(1, 16))
    ids = _channel_ids(data)

    def drop(record_kind: str, record: Any, _schema: Any) -> Any:
        if record_kind != "message":
            return record
        if whole and ids and record.channel_id == ids[channel % len(ids)]:
            record.data = _drop_field(record.data, rng, number)
        elif not whole and rng.random() < 0.05:
            record.data = _drop_field(record.data, rng)
        return record

    return _rewrite(data, drop)


def _channel_ids(data: bytes) -> list[int]:
    from mcap.reader import make_reader

    summary = make_reader(io.BytesIO(data)).get_summary()
    return sorted(summary.channels) if summary is not None else []


def _channel_count(data: bytes) -> int:
    return len(_channel_ids(data))


def mutate_mcap(
    data: bytes, rng: np.random.Generator, kind: str | None = None
) -> tuple[str, bytes]:
    """A damaged copy of a valid MCAP file: ``(kind, bytes)``.

    A drawn kind is one of the later kinds (``field_drop`` ...) as often as any other; the draw
    for that comes from a child generator of ``rng``, so a seed that draws one of the first kinds
    makes the same file as it did before those were added.

    Args:
        data: The good file's bytes.
        rng: Source of the mutation.
        kind: One of :data:`MCAP_MUTATIONS` (default: drawn).
    """
    if kind is None:
        later = MCAP_MUTATIONS[_FIRST_KINDS:]
        child = rng.spawn(1)[0]
        if child.random() < len(later) / len(MCAP_MUTATIONS):
            kind = later[int(child.integers(len(later)))]
            return kind, _mutate_later_kind(data, child, kind)
        kind = MCAP_MUTATIONS[int(rng.integers(_FIRST_KINDS))]
    if kind in MCAP_MUTATIONS[_FIRST_KINDS:]:
        return kind, _mutate_later_kind(data, rng, kind)
    n = len(data)
    if kind == "truncate":
        return kind, data[: int(rng.integers(n))]
    if kind == "flip":
        return kind, _flip_bits(data, rng, int(rng.integers(1, 9)))
    if kind in ("bytes", "zero"):
        at = int(rng.integers(n))
        size = int(rng.integers(1, 65))
        fill = rng.bytes(size) if kind == "bytes" else bytes(size)
        return kind, data[:at] + fill[: n - at] + data[at + size :]
    if kind == "record_length":
        starts = _record_starts(data)
        at = starts[int(rng.integers(len(starts)))]
        (old,) = struct.unpack_from("<Q", data, at + 1)
        new = [0, 1, old - 1, old + 1, old * 2, 2**63, 2**64 - 1, n][int(rng.integers(8))]
        return kind, data[: at + 1] + struct.pack("<Q", max(0, min(new, 2**64 - 1))) + data[
            at + 9 :
        ]

    def edit(record_kind: str, record: Any, schema: Any) -> Any:
        picked = rng.random()
        if record_kind == "message" and kind in ("payload_flip", "field_edit") and picked < 0.05:
            from mcap.records import Message

            payload = (
                _flip_bits(record.data, rng, int(rng.integers(1, 4)))
                if kind == "payload_flip"
                else _field_edit(record.data, schema, rng)
            )
            log_time = record.log_time
            if kind == "field_edit" and rng.random() < 0.1:
                log_time = [2**63 - 1, 2**63, 2**64 - 1][int(rng.integers(3))]
            return Message(
                channel_id=record.channel_id,
                sequence=record.sequence,
                log_time=log_time,
                publish_time=record.publish_time,
                data=payload,
            )
        if record_kind == "schema" and kind == "schema" and rng.random() < 0.3:
            from mcap.records import Schema

            return Schema(
                id=record.id,
                name=record.name,
                encoding=record.encoding,
                data=_flip_bits(record.data, rng, 3),
            )
        if record_kind == "metadata" and kind == "metadata" and record.name == "edlc.run":
            from mcap.records import Metadata

            values = dict(record.metadata)
            key = sorted(values)[int(rng.integers(len(values)))] if values else "dt_ns"
            choice = _EXTREME_VALUES[int(rng.integers(len(_EXTREME_VALUES)))]
            if rng.random() < 0.3:
                values[key] = _flip_bits(values.get(key, "").encode(), rng, 1).decode("latin-1")
            else:
                values[key] = json.dumps(choice)
            return Metadata(name=record.name, metadata=values)
        return record

    return kind, _rewrite(data, edit)


def exercise_run(path: Path) -> str:
    """Read a run as users do; ``"read"``, or the :class:`~edlc.errors.EdlcError`'s message.

    The outcome is that of :func:`~edlc.record.reader.read_all` and of what ``edlc info``
    prints. A file they read is then read as ``edlc replay --verify`` compares it (every
    message, by mcap's own reader) and as ``edlc replay`` shows it (the per-tick views and the
    JSON records); those may refuse a damaged file with an ``EdlcError`` too (the outcome stays
    ``"read"``). Every exception that is not an ``EdlcError`` propagates: that is a crash.
    """
    from edlc.errors import EdlcError
    from edlc.experiment.verify import iter_messages
    from edlc.record.info import format_summary, run_summary
    from edlc.record.reader import read_all
    from edlc.replay.playback import open_playback

    try:
        read_all(path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            format_summary(run_summary(path))
    except EdlcError as exc:
        return f"error: {exc}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for read in (
            lambda: sum(1 for _ in iter_messages(path)),
            lambda: sum(1 for _ in open_playback(path).views()),
            lambda: sum(1 for _ in open_playback(path).records()),
        ):
            with contextlib.suppress(EdlcError):  # a refusal in one line is a fine outcome
                read()
    return "read"


# -- user inputs ----------------------------------------------------------------------------------
def _paths(tree: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path of nested dicts and lists (leaves and inner nodes)."""
    out = [prefix] if prefix else []
    if len(prefix) > 24:  # a deep chain from an earlier edit: its top is enough
        return out
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out += _paths(v, (*prefix, i))
    return out


def _set(tree: Any, path: tuple[Any, ...], value: Any, delete: bool = False) -> None:
    for key in path[:-1]:
        tree = tree[key]
    if delete:
        del tree[path[-1]]
    else:
        tree[path[-1]] = value


def _mutate_tree(doc: Any, rng: np.random.Generator) -> Any:
    """One structural edit of a parsed document."""
    paths = _paths(doc)
    path = paths[int(rng.integers(len(paths)))]
    action = int(rng.integers(5))
    if action == 0:
        _set(doc, path, None, delete=True)
    elif action == 1:
        _set(doc, path, _EXTREME_VALUES[int(rng.integers(len(_EXTREME_VALUES)))])
    elif action == 2:  # an unknown key next to it
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        if isinstance(parent, dict):
            parent["unknown_key"] = 1
    elif action == 3:  # deep nesting
        depth = int(rng.choice([50, 200, 2000]))
        deep: Any = 1
        for _ in range(depth):
            deep = {"type": "negate", "child": deep} if rng.random() < 0.5 else [deep]
        _set(doc, path, deep)
    else:
        _set(doc, path, [] if rng.random() < 0.5 else {})
    return doc


def mutate_input(kind: str, good: Path, rng: np.random.Generator) -> tuple[str, bytes]:
    """A malformed copy of a good input file: ``(suffix, bytes)``.

    Args:
        kind: ``"scenario"`` (TOML), ``"xbt"`` (JSON) or ``"sweep"`` (TOML).
        good: The good file.
        rng: Source of the mutation.
    """
    text = good.read_bytes()
    suffix = good.suffix
    if rng.random() < 0.2:  # byte damage of the text itself
        return suffix, _flip_bits(text, rng, int(rng.integers(1, 6)))
    doc = json.loads(text) if suffix == ".json" else tomllib.loads(text.decode())
    for _ in range(int(rng.integers(1, 4))):
        doc = _mutate_tree(doc, rng)
    if suffix == ".json":
        try:
            return suffix, json.dumps(doc, allow_nan=True).encode()
        except (ValueError, RecursionError):
            return suffix, b"{"
    try:
        return suffix, tomli_w.dumps(_tomlable(doc)).encode()
    except (TypeError, ValueError, RecursionError):
        return suffix, b"[broken"


def _tomlable(value: Any) -> Any:
    """TOML has no null and no top-level array: drop ``None``, wrap the rest."""
    if isinstance(value, dict):
        return {str(k): _tomlable(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_tomlable(v) for v in value if v is not None]
    return value


def exercise_input(kind: str, path: Path) -> str:
    """Load and check an input file as the CLI does; ``"accepted"`` or the error's message.

    Every exception that is not an ``EdlcError`` propagates: that is a crash.
    """
    from edlc.errors import EdlcError

    try:
        if kind == "scenario":
            from edlc.sim.scenario import load_scenario

            load_scenario(path)
        elif kind == "xbt":
            from edlc.sim.rescue import leaf_registry
            from edlc.xbt.check import check
            from edlc.xbt.io import load

            check(load(path), leaf_registry())
        else:
            from edlc.lifecycle.sweep.spec import load_sweep

            load_sweep(path, path.parent / "out")
    except EdlcError as exc:
        return f"error: {exc}"
    return "accepted"
