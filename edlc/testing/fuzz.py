"""Mutation fuzzing of recorded runs and of user inputs (``tests/fuzz/``, ``benchmarks/fuzz.py``).

The rule under test: **any** file or input gives an :class:`~edlc.errors.EdlcError` (which the CLI
prints as one ``error:`` line) or a result, never another exception, and within a time bound.

* :func:`mutate_mcap` makes a damaged MCAP file from a good one: truncation, bit flips, random
  bytes, zeroed ranges, edited record lengths (container damage, which CRCs may catch), and
  re-written valid containers whose content is bad: payload bit flips, protobuf-aware edits
  (extreme scalars, repeated fields cut short, a cleared point layout), damaged schemas and
  ``edlc.run`` metadata (which no CRC covers). :func:`exercise_run` reads a file the way users do
  (``read_run``, every topic's frames, what ``edlc info`` prints).
* :func:`mutate_input` makes a malformed scenario, XBT design or sweep file from a good one
  (values of the wrong type, out of range, non-finite, huge, deep nesting, unknown keys, byte
  damage); :func:`exercise_input` loads and checks it as ``edlc simulate``, ``edlc xbt check`` and
  ``edlc sweep --dry-run`` do.

Mutations are drawn from a :class:`numpy.random.Generator`, so a case is reproduced by its seed.
"""

from __future__ import annotations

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
)
"""The kinds of damage :func:`mutate_mcap` makes."""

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


def _rewrite(data: bytes, edit: Callable[[str, Any, Any], Any]) -> bytes:
    """Re-write a valid MCAP file record by record with ``edit`` applied (CRCs made valid).

    ``edit(kind, record, context)`` returns the record to write (``kind``: ``schema``,
    ``metadata``, ``message``).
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
    for cid, channel in sorted(summary.channels.items()):
        channels[cid] = writer.register_channel(
            channel.topic, channel.message_encoding, schemas.get(channel.schema_id, 0)
        )
    for meta in reader.iter_metadata():
        meta = edit("metadata", meta, None)
        writer.add_metadata(meta.name, dict(meta.metadata))
    for att in reader.iter_attachments():
        writer.add_attachment(att.log_time, att.create_time, att.name, att.media_type, att.data)
    for message_schema, _, stored_message in reader.iter_messages(log_time_order=False):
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


def mutate_mcap(
    data: bytes, rng: np.random.Generator, kind: str | None = None
) -> tuple[str, bytes]:
    """A damaged copy of a valid MCAP file: ``(kind, bytes)``.

    Args:
        data: The good file's bytes.
        rng: Source of the mutation.
        kind: One of :data:`MCAP_MUTATIONS` (default: drawn).
    """
    kind = kind or MCAP_MUTATIONS[int(rng.integers(len(MCAP_MUTATIONS)))]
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

    Every exception that is not an ``EdlcError`` propagates: that is a crash.
    """
    from edlc.errors import EdlcError
    from edlc.record.info import format_summary, run_summary
    from edlc.record.reader import read_all

    try:
        read_all(path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            format_summary(run_summary(path))
    except EdlcError as exc:
        return f"error: {exc}"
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
