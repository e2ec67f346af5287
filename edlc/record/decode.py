"""Decoding of recorded messages into pandas DataFrames, column-wise.

One function per schema turns the (encoded) messages of one topic into one or more tables. Own
schemas are parsed with the generated classes; per-element arrays become columns by
``np.concatenate`` over messages and per-message values by ``np.repeat`` (no per-row Python loop).
Long format: one row per robot per tick for ``edlc.SwarmState``, per event for
``edlc.RewardEvents``, per message for ``edlc.TeacherMessages``, per edge for graphs and teacher
models, per visit for ``edlc.XbtTrace``, per point for ``foxglove.PointCloud``.

A topic read by :func:`~edlc.record.read_run` comes as a
:class:`~edlc.record._columns.MessageBatch` (its payloads in one buffer): the messages of an own
schema are then parsed all at once by a compiled decoder (:mod:`edlc.record._bulk`) into
:class:`~edlc.record._columns.Columns`, which the same table builders take in place of parsed
messages, for the same frames. Whatever the decoder does not read exactly as protobuf does (a
damaged payload, an unusual encoding) is parsed message by message, as before.

Recorded values are not trusted, and they are checked here, once, for every reader: a channel
whose messages cannot be what its topic and schema require (:func:`unfit_channel`: a known schema
under another message encoding than ``protobuf``, a standard edlc topic with another schema) has
all its messages skipped, and a topic of a known schema always decodes to the columns of that
schema (no rows when nothing decodes), so no reader meets a table without a field it indexes.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable, Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np
import pandas as pd
from google.protobuf.json_format import MessageToDict
from mcap.records import Message, Schema
from mcap_protobuf.decoder import DecoderFactory

from edlc.record import schemas as S
from edlc.record._columns import Columns, MessageBatch
from edlc.record.errors import InvalidRecordError

__all__ = [
    "DEFAULT_TABLE",
    "PROTOBUF",
    "decode_messages",
    "decode_tables",
    "parse_messages",
    "topic_schema",
    "unfit_channel",
]

DEFAULT_TABLE = "default"
Tables = dict[str, pd.DataFrame]

_REWARD_KINDS = [k.name.lower() for k in S.RewardKind]
_MESSAGE_KINDS = [k.name.lower() for k in S.MessageKind]
_STATUSES = [k.name.lower() for k in S.XbtStatus]
_LEVELS = [k.name.lower() for k in S.LogLevel]


def _categorical(codes: np.ndarray, names: Sequence[str]) -> pd.Categorical:
    codes = np.asarray(codes, dtype=np.int64)
    codes = np.where((codes >= 0) & (codes < len(names)), codes, -1)  # unknown code -> NaN
    return pd.Categorical.from_codes(codes, categories=list(names))


Parsed = Sequence[Any] | Columns
"""The messages of a topic: parsed protobuf messages, or a batch's columns."""


def _scalars(parsed: Parsed, name: str, dtype: Any) -> np.ndarray:
    if isinstance(parsed, Columns):
        return parsed.scalars(name, dtype)
    return np.fromiter((getattr(p, name) for p in parsed), dtype=dtype, count=len(parsed))


def _strings(parsed: Parsed, name: str) -> np.ndarray:
    if isinstance(parsed, Columns):
        return parsed.strings(name)
    return np.array([getattr(p, name) for p in parsed], dtype=object)


def _frame(cols: dict[str, Any]) -> pd.DataFrame:
    """A DataFrame from column arrays; object arrays of str become pandas' string dtype."""
    out = {}
    for name, values in cols.items():
        if isinstance(values, np.ndarray) and values.dtype == object:
            values = pd.array(values, dtype="str")
        out[name] = values
    return pd.DataFrame(out, copy=False)  # the arrays are new: no copy into blocks


def _arrays(parsed: Parsed, name: str, dtype: Any) -> np.ndarray:
    if isinstance(parsed, Columns):
        return parsed.arrays(name, dtype)
    if not parsed:
        return np.zeros(0, dtype=dtype)
    return np.concatenate([np.array(getattr(p, name), dtype=dtype) for p in parsed])


def _lengths(parsed: Parsed, name: str) -> np.ndarray:
    if isinstance(parsed, Columns):
        return parsed.lengths(name)
    return np.fromiter((len(getattr(p, name)) for p in parsed), dtype=np.int64, count=len(parsed))


def _index_within(lengths: np.ndarray) -> np.ndarray:
    """0..len-1 for every message, concatenated (the robot / element index)."""
    total = int(lengths.sum())
    if len(lengths) and (lengths == lengths[0]).all():  # every message as long: a tiling
        return np.tile(np.arange(lengths[0], dtype=np.int32), len(lengths))
    starts = np.cumsum(lengths) - lengths
    within: np.ndarray = np.arange(total, dtype=np.int64) - np.repeat(starts, lengths)
    return within.astype(np.int32)


def _optional_arrays(parsed: Parsed, name: str, lengths: np.ndarray) -> np.ndarray | None:
    """An optional per-robot float array; messages that lack it give NaN."""
    have = _lengths(parsed, name)
    if not have.any():
        return None
    if isinstance(parsed, Columns):
        out = np.full(int(lengths.sum()), np.nan)
        ok = have == lengths
        out[np.repeat(ok, lengths)] = parsed.arrays(name, np.float64)[np.repeat(ok, have)]
        return out
    parts = [
        np.array(getattr(p, name), dtype=np.float64) if h == n else np.full(n, np.nan)
        for p, h, n in zip(parsed, have, lengths, strict=True)
    ]
    return np.concatenate(parts)


def _swarm_state(parsed: Parsed) -> Tables:
    n = _lengths(parsed, "node")
    cols: dict[str, Any] = {
        "tick": np.repeat(_scalars(parsed, "tick", np.int64), n),
        "episode": np.repeat(_scalars(parsed, "episode", np.int32), n),
        "swarm": np.repeat(_scalars(parsed, "swarm", np.int32), n),
        "robot": _index_within(n),
        "node": _arrays(parsed, "node", np.int32),
        "target": _arrays(parsed, "target", np.int32),
        "carrying": _arrays(parsed, "carrying", np.bool_),
        "teacher": _arrays(parsed, "teacher", np.int32),
        "reward": _arrays(parsed, "reward", np.float64),
        "activity": _arrays(parsed, "activity", np.int32),
    }
    for name in ("x", "y", "heading"):
        values = _optional_arrays(parsed, name, n)
        if values is not None:
            cols[name] = values
    return {DEFAULT_TABLE: _frame(cols)}


def _rewards(parsed: Parsed) -> Tables:
    n = _lengths(parsed, "robot")
    return {
        DEFAULT_TABLE: _frame(
            {
                "tick": np.repeat(_scalars(parsed, "tick", np.int64), n),
                "episode": np.repeat(_scalars(parsed, "episode", np.int32), n),
                "swarm": np.repeat(_scalars(parsed, "swarm", np.int32), n),
                "robot": _arrays(parsed, "robot", np.int32),
                "kind": _categorical(_arrays(parsed, "kind", np.int64), _REWARD_KINDS),
                "value": _arrays(parsed, "value", np.float64),
            }
        )
    }


def _sample_batches(parsed: Parsed) -> Tables:
    n = _lengths(parsed, "src")
    return {
        DEFAULT_TABLE: _frame(
            {
                "tick": np.repeat(_scalars(parsed, "tick", np.int64), n),
                "episode": np.repeat(_scalars(parsed, "episode", np.int32), n),
                "swarm": np.repeat(_scalars(parsed, "swarm", np.int32), n),
                "teacher": np.repeat(_strings(parsed, "teacher"), n),
                "robot": _arrays(parsed, "robot", np.int32),
                "sample_tick": _arrays(parsed, "sample_tick", np.int64),
                "src": _arrays(parsed, "src", np.int32),
                "dst": _arrays(parsed, "dst", np.int32),
                "cost": _arrays(parsed, "cost", np.float64),
                "failed": _arrays(parsed, "failed", np.bool_),
            }
        )
    }


def _teacher_messages(parsed: Parsed) -> Tables:
    n = _lengths(parsed, "messages")
    items = (
        parsed.items("messages")
        if isinstance(parsed, Columns)
        else [m for p in parsed for m in p.messages]
    )
    return {
        DEFAULT_TABLE: _frame(
            {
                "tick": np.repeat(_scalars(parsed, "tick", np.int64), n),
                "episode": np.repeat(_scalars(parsed, "episode", np.int32), n),
                "swarm": np.repeat(_scalars(parsed, "swarm", np.int32), n),
                "kind": _categorical(_scalars(items, "kind", np.int64), _MESSAGE_KINDS),
                "sender": _strings(items, "sender"),
                "receiver": _strings(items, "receiver"),
                "entries": _scalars(items, "entries", np.int64),
                "corrupted": _scalars(items, "corrupted", np.int64),
                "dropped": _scalars(items, "dropped", np.int64),
                "expected_reward": _scalars(items, "expected_reward", np.float64),
                "epsilon": _scalars(items, "epsilon", np.float64),
                "samples": _scalars(items, "samples", np.int64),
                "accepted": _scalars(items, "accepted", np.bool_),
                "node": _strings(items, "node"),
            }
        )
    }


def _edges(parsed: Parsed, head: dict[str, Any]) -> pd.DataFrame:
    n = _lengths(parsed, "edge_src")
    cols = {k: np.repeat(v, n) for k, v in head.items()}
    cols["edge_src"] = _arrays(parsed, "edge_src", np.int32)
    cols["edge_dst"] = _arrays(parsed, "edge_dst", np.int32)
    cols["edge_cost"] = _arrays(parsed, "edge_cost", np.float64)
    return _frame(cols)


def _graph(parsed: Parsed) -> Tables:
    head = {
        "tick": _scalars(parsed, "tick", np.int64),
        "episode": _scalars(parsed, "episode", np.int32),
        "reason": _strings(parsed, "reason"),
    }
    n = _lengths(parsed, "node_x")
    node = _index_within(n)
    home = np.repeat(_scalars(parsed, "home", np.int32), n)
    victim = np.zeros(len(node), dtype=bool)
    starts = np.cumsum(n) - n
    sites = _arrays(parsed, "victim_sites", np.int64)
    of = np.repeat(np.arange(len(n)), _lengths(parsed, "victim_sites"))  # snapshot of each site
    inside = (sites >= 0) & (sites < n[of])
    victim[starts[of][inside] + sites[inside]] = True
    nodes = _frame(
        {
            **{k: np.repeat(v, n) for k, v in head.items()},
            "node": node,
            "x": _arrays(parsed, "node_x", np.float64),
            "y": _arrays(parsed, "node_y", np.float64),
            "home": node == home,
            "victim_site": victim,
        }
    )
    edges = _edges(parsed, head)
    return {DEFAULT_TABLE: edges, "edges": edges, "nodes": nodes}


def _teacher_model(parsed: Parsed) -> Tables:
    head = {
        "tick": _scalars(parsed, "tick", np.int64),
        "episode": _scalars(parsed, "episode", np.int32),
        "teacher": _strings(parsed, "teacher"),
        "version": _strings(parsed, "version"),
        "epsilon": _scalars(parsed, "epsilon", np.float64),
        "model_error": _scalars(parsed, "model_error", np.float64),
    }
    return {DEFAULT_TABLE: _edges(parsed, head)}


def _xbt_trace(parsed: Parsed) -> Tables:
    n = _lengths(parsed, "node")
    table: dict[str, int] = {}
    codes = []
    if isinstance(parsed, Columns):
        flat, counts = parsed.strings("node_ids"), parsed.lengths("node_ids")
        cuts = np.cumsum(counts).tolist()
        id_tables = [flat[a:b] for a, b in zip([0, *cuts[:-1]], cuts, strict=True)]
        visits = np.split(parsed.arrays("node", np.int64), np.cumsum(n)[:-1])
    else:
        id_tables = [p.node_ids for p in parsed]
        visits = [np.array(p.node, dtype=np.int64) for p in parsed]
    for ids, idx in zip(id_tables, visits, strict=True):  # per message: one global table
        local = np.array([table.setdefault(s, len(table)) for s in ids], dtype=np.int64)
        if len(local) == 0:
            codes.append(np.full(len(idx), -1, dtype=np.int64))
            continue
        ok = (idx >= 0) & (idx < len(local))
        codes.append(np.where(ok, local[np.clip(idx, 0, len(local) - 1)], -1))
    node = pd.Categorical.from_codes(
        np.concatenate(codes) if codes else np.zeros(0, np.int64), categories=list(table)
    )
    return {
        DEFAULT_TABLE: _frame(
            {
                "tick": np.repeat(_scalars(parsed, "tick", np.int64), n),
                "episode": np.repeat(_scalars(parsed, "episode", np.int32), n),
                "swarm": np.repeat(_scalars(parsed, "swarm", np.int32), n),
                "node": node,
                "agent": _arrays(parsed, "agent", np.int32),
                "status": _categorical(_arrays(parsed, "status", np.int64), _STATUSES),
                "reward": _arrays(parsed, "reward", np.float64),
            }
        )
    }


def _one_row_per_message(parsed: Parsed, message_class: Any) -> Tables:
    cols: dict[str, Any] = {}
    for f in message_class.DESCRIPTOR.fields:
        if f.type == f.TYPE_STRING:
            cols[f.name] = _strings(parsed, f.name)
        elif f.type == f.TYPE_BYTES:
            cols[f.name] = pd.array(_strings(parsed, f.name), dtype=object)
        elif f.type in (f.TYPE_DOUBLE, f.TYPE_FLOAT):
            cols[f.name] = _scalars(parsed, f.name, np.float64)
        elif f.type == f.TYPE_BOOL:
            cols[f.name] = _scalars(parsed, f.name, np.bool_)
        elif f.type in (f.TYPE_UINT64, f.TYPE_INT64, f.TYPE_FIXED64, f.TYPE_SFIXED64):
            cols[f.name] = _scalars(parsed, f.name, np.int64)
        else:
            cols[f.name] = _scalars(parsed, f.name, np.int32)
    return {DEFAULT_TABLE: _frame(cols)}


class _BadMessages(ValueError):
    """Raised by a decoder: these messages (indices) do not fit with the others."""

    def __init__(self, indices: list[int]) -> None:
        super().__init__(f"{len(indices)} messages do not fit")
        self.indices = indices


_POINT_KINDS = {1: "u1", 2: "i1", 3: "<u2", 4: "<i2", 5: "<u4", 6: "<i4", 7: "<f4", 8: "<f8"}
"""``foxglove.PackedElementField`` numeric types and their numpy formats."""
MAX_POINT_STRIDE = 1 << 16
"""The widest point a layout may declare (edlc writes 12 bytes)."""


def point_dtype(cloud: Any) -> np.dtype | None:
    """The numpy record type of a ``foxglove.PointCloud``'s points, ``None`` if its layout is bad.

    A bad layout: a stride of 0 or above :data:`MAX_POINT_STRIDE`, a field outside the stride,
    two fields of one name (fields may overlap, as numpy allows). Fields of unknown type are left
    out. This is the one place a point layout is checked: the tables and ``edlc replay --json``
    both use it.
    """
    fields = [f for f in cloud.fields if f.type in _POINT_KINDS]
    stride = int(cloud.point_stride)
    if not 0 < stride <= MAX_POINT_STRIDE:
        return None
    try:
        return np.dtype(
            {
                "names": [f.name for f in fields],
                "formats": [_POINT_KINDS[f.type] for f in fields],
                "offsets": [int(f.offset) for f in fields],
                "itemsize": stride,
            }
        )
    except (ValueError, TypeError, OverflowError):  # outside the stride, one name twice
        return None


_POINT_REQUIRED = frozenset(("x", "y"))
"""The point fields every reader of positions indexes: a layout without them does not decode."""


class _Layout:
    """The layout fields of a point cloud (what :func:`point_dtype` reads), from columns."""

    def __init__(self, stride: int, names: Any, offsets: Any, types: Any) -> None:
        self.point_stride = stride
        self.fields = [
            SimpleNamespace(name=n, offset=o, type=t)
            for n, o, t in zip(names, offsets, types, strict=True)
        ]


def _batch_point_cloud(cols: Columns, ticks: np.ndarray) -> Tables:
    """:func:`_point_cloud` of columns when every message has one layout; else raises."""
    n = len(cols)
    strides = cols.scalars("point_stride", np.int64)
    items = cols.items("fields")
    k = cols.lengths("fields")
    names = items.strings("name")
    offsets = items.scalars("offset", np.int64)
    types = items.scalars("type", np.int64)
    if n == 0 or not (k == k[0]).all() or not (strides == strides[0]).all():
        raise ValueError("several point layouts")
    shape = (n, int(k[0]))
    grids = [names.reshape(shape), offsets.reshape(shape), types.reshape(shape)]
    if not all((g == g[:1]).all() for g in grids):
        raise ValueError("several point layouts")
    dt = point_dtype(_Layout(int(strides[0]), names[: k[0]], offsets[: k[0]], types[: k[0]]))
    if dt is None or not set(dt.names or ()) >= _POINT_REQUIRED:
        raise ValueError("a bad point layout")
    spans = cols.fields["data"].values.copy()
    spans[:, 1] -= (spans[:, 1] - spans[:, 0]) % dt.itemsize  # whole points only
    points = np.frombuffer(cols.gather(spans), dtype=dt)
    per = (spans[:, 1] - spans[:, 0]) // dt.itemsize
    out: dict[str, Any] = {"tick": np.repeat(ticks, per), "robot": _index_within(per)}
    for name in dt.names or ():
        out[name] = points[name].astype(np.float64)
    return {DEFAULT_TABLE: _frame(out)}


def _point_cloud(parsed: Sequence[Any], ticks: np.ndarray) -> Tables:
    blocks = []
    bad = []
    for i, p in enumerate(parsed):  # per message (a vectorised frombuffer each)
        dt = point_dtype(p)
        if dt is None:
            bad.append(i)
            dt = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
        usable = len(p.data) - len(p.data) % dt.itemsize
        blocks.append(np.frombuffer(p.data[:usable], dtype=dt))
    if bad:  # a layout that is not one: the message does not fit with the others
        raise _BadMessages(bad)
    n = np.array([len(b) for b in blocks], dtype=np.int64)
    cols: dict[str, Any] = {"tick": np.repeat(ticks, n), "robot": _index_within(n)}
    layouts = Counter(b.dtype.names for b in blocks)
    names = layouts.most_common(1)[0][0] if blocks else ("x", "y", "z")
    fit = set(names or ()) >= _POINT_REQUIRED
    odd = [i for i, b in enumerate(blocks) if not fit or b.dtype.names != names]
    if odd:  # one layout for the topic, with x and y: a damaged message may have another
        raise _BadMessages(odd)
    for name in names or ():
        cols[name] = (
            np.concatenate([b[name].astype(np.float64) for b in blocks]) if blocks else np.zeros(0)
        )
    return {DEFAULT_TABLE: _frame(cols)}


def _log(parsed: Parsed, ticks: np.ndarray) -> Tables:
    return {
        DEFAULT_TABLE: _frame(
            {
                "tick": ticks,
                "level": _categorical(_scalars(parsed, "level", np.int64), _LEVELS),
                "name": _strings(parsed, "name"),
                "message": _strings(parsed, "message"),
            }
        )
    }


_OWN: dict[str, Callable[[Parsed], Tables]] = {
    "edlc.SwarmState": _swarm_state,
    "edlc.RewardEvents": _rewards,
    "edlc.TeacherMessages": _teacher_messages,
    "edlc.GraphSnapshot": _graph,
    "edlc.TeacherModel": _teacher_model,
    "edlc.SampleBatch": _sample_batches,
    "edlc.XbtTrace": _xbt_trace,
    "edlc.WorldEvent": lambda p: _one_row_per_message(p, S.WorldEvent),
    "edlc.EpisodeSummary": lambda p: _one_row_per_message(p, S.EpisodeSummary),
}
_FOXGLOVE: dict[str, tuple[Any, Callable[[Any, np.ndarray], Tables]]] = {
    "foxglove.PointCloud": (S.PointCloud, _point_cloud),
    "foxglove.Log": (S.Log, _log),
}


PROTOBUF = "protobuf"
"""The message encoding of every own and Foxglove schema (the only one they decode from)."""

_KNOWN = frozenset(_OWN) | frozenset(_FOXGLOVE)
_TOPIC_SCHEMAS = {
    S.GRAPH_TOPIC: "edlc.GraphSnapshot",
    S.EVENTS_TOPIC: "edlc.WorldEvent",
    S.STATE_TOPIC: "edlc.SwarmState",
    S.REWARDS_TOPIC: "edlc.RewardEvents",
    S.MESSAGES_TOPIC: "edlc.TeacherMessages",
    S.EPISODES_TOPIC: "edlc.EpisodeSummary",
    S.SAMPLES_TOPIC: "edlc.SampleBatch",
    S.TRACE_TOPIC: "edlc.XbtTrace",
}
_PATTERN_SCHEMAS = (
    (re.compile(r"/swarm/(?:[0-9]+/)?poses"), "foxglove.PointCloud"),
    (re.compile(r"/teachers/[^/]+/model"), "edlc.TeacherModel"),
)


def topic_schema(topic: str) -> str | None:
    """The schema a standard edlc topic requires (``/episodes``: ``edlc.EpisodeSummary``).

    Readers index the tables of these topics by name (``run.frame("/episodes")["reward"]``), so
    their messages must be of that schema. ``None`` for other topics (any schema; ``/log`` is
    left open too, as a name other tools use).
    """
    if topic in _TOPIC_SCHEMAS:
        return _TOPIC_SCHEMAS[topic]
    for pattern, name in _PATTERN_SCHEMAS:
        if pattern.fullmatch(topic):
            return name
    return None


def unfit_channel(topic: str | None, schema: Schema | None, encoding: str) -> str | None:
    """Why no message of a channel can decode as its topic and schema require (``None``: fit).

    The one check of the channels: every decode (:func:`parse_messages`, :func:`decode_tables`)
    skips all messages of an unfit channel, and :class:`~edlc.record.Run` names the reason in
    its warning.

    Args:
        topic: The channel's topic (``None``: no topic requirement).
        schema: The channel's schema.
        encoding: The channel's message encoding.

    Returns:
        The reason in words (``"its message encoding is 'cbor', not 'protobuf'"``), or ``None``.
    """
    name = schema.name if schema is not None else ""
    need = topic_schema(topic) if topic is not None else None
    if need is not None and name != need:
        return f"its schema is {name or 'none'!r}, not {need} as the topic requires"
    if name in _KNOWN and encoding != PROTOBUF:
        return f"its message encoding is {encoding!r}, not {PROTOBUF!r} as {name} requires"
    return None


def _empty_tables(name: str) -> Tables:
    """The tables of a known schema with no rows (its columns and dtypes); else ``tick`` only."""
    if name in _OWN:
        return _OWN[name]([])
    if name in _FOXGLOVE:
        return _FOXGLOVE[name][1]([], np.zeros(0, dtype=np.int64))
    return {DEFAULT_TABLE: _frame({"tick": np.zeros(0, dtype=np.int64)})}


def _parser(schema: Schema | None, encoding: str) -> Callable[[bytes], Any] | None:
    """How to parse one payload: the own/Foxglove class, a decoder from the schema, or none."""
    name = schema.name if schema is not None else ""
    cls = S.OWN_SCHEMAS.get(name) or _FOXGLOVE.get(name, (None,))[0]
    if cls is not None and encoding == PROTOBUF:
        return cls.FromString  # type: ignore[no-any-return]
    if schema is None:
        return None
    try:
        return DecoderFactory().decoder_for(encoding, schema)
    except Exception as exc:  # a damaged schema: its descriptors do not load
        raise InvalidRecordError(
            f"schema {name!r} (id {schema.id}) is damaged: {type(exc).__name__}: {exc}"
        ) from None


def parse_messages(
    schema: Schema | None,
    encoding: str,
    messages: Sequence[Message],
    topic: str | None = None,
) -> tuple[list[Any], list[Message], int]:
    """Parse payloads, skipping those that do not parse: ``(parsed, their messages, skipped)``.

    Every message of an unfit channel (:func:`unfit_channel`) is skipped.

    Raises:
        InvalidRecordError: The schema is damaged (its descriptors do not load).
    """
    parse = _parser(schema, encoding)
    if unfit_channel(topic, schema, encoding) is not None:
        return [], [], len(messages)
    if parse is None:
        return [m.data for m in messages], list(messages), 0
    try:
        return [parse(m.data) for m in messages], list(messages), 0
    except Exception:  # at least one damaged payload: parse one by one and skip the bad ones
        pass
    parsed, kept = [], []
    for m in messages:
        try:
            parsed.append(parse(m.data))
        except Exception:
            continue
        kept.append(m)
    return parsed, kept, len(messages) - len(kept)


def decode_messages(
    schema: Schema | None,
    encoding: str,
    messages: Sequence[Message],
    topic: str | None = None,
) -> list[Any]:
    """Decode messages to protobuf objects (own/Foxglove classes, else from the stored schema).

    Payloads that do not parse are skipped (:func:`parse_messages` counts them), and so is every
    message of an unfit channel (:func:`unfit_channel`).

    Args:
        schema: The channel's schema (``None`` for schemaless channels).
        encoding: The channel's message encoding.
        messages: The messages.
        topic: The channel's topic (checked against :func:`topic_schema`; ``None``: not).

    Returns:
        Decoded messages; for non-protobuf channels, the raw payloads.

    Raises:
        InvalidRecordError: The schema is damaged.
    """
    return parse_messages(schema, encoding, messages, topic)[0]


def _tables(
    name: str, encoding: str, parsed: Sequence[Any], messages: Sequence[Message], dt_ns: int
) -> Tables:
    if name in _OWN and encoding == "protobuf":
        return _OWN[name](parsed)
    ticks = np.fromiter((m.log_time // dt_ns for m in messages), np.int64, len(messages))
    if name in _FOXGLOVE and encoding == "protobuf":
        return _FOXGLOVE[name][1](parsed, ticks)
    if parsed and not isinstance(parsed[0], bytes):
        rows = [MessageToDict(p, preserving_proto_field_name=True) for p in parsed]
        frame = pd.DataFrame(rows)
        frame.insert(0, "tick", ticks)
        return {DEFAULT_TABLE: frame}
    return {DEFAULT_TABLE: _frame({"tick": ticks, "data": list(parsed)})}


_BATCH_FOXGLOVE = {"foxglove.PointCloud": _batch_point_cloud, "foxglove.Log": _log}


def _batch_tables(name: str, batch: MessageBatch, dt_ns: int) -> Tables | None:
    """The tables of a batch of a known schema by the compiled decoder; ``None``: not so."""
    from edlc.record import _bulk  # numba: only when a topic is decoded

    cls = S.OWN_SCHEMAS.get(name) or _FOXGLOVE[name][0]
    try:
        columns = _bulk.decode_columns(batch, cls.DESCRIPTOR)
        if columns is None:
            return None
        if name in _OWN:
            return _OWN[name](columns)
        ticks = batch.log_time.astype(np.int64) // dt_ns
        return _BATCH_FOXGLOVE[name](columns, ticks)
    except Exception:  # a value that does not fit its column: parse message by message
        return None


def decode_tables(
    schema: Schema | None,
    encoding: str,
    messages: Sequence[Message],
    dt_ns: int,
    topic: str | None = None,
) -> tuple[Tables, int]:
    """Decode the messages of one topic into its tables (``"default"`` is always present).

    Recorded values are not trusted: a message that does not parse, or whose values do not make
    rows (arrays of different lengths, out-of-range numbers, a bad point layout), is skipped and
    counted; the others are decoded. Every message of an unfit channel (:func:`unfit_channel`)
    is skipped, and its tables are those of the schema its topic requires (or of its own known
    schema), with no rows: a known schema's tables always have its columns.

    Args:
        schema: The channel's schema.
        encoding: The channel's message encoding.
        messages: The topic's messages in file order.
        dt_ns: Tick duration, to derive ``tick`` from ``log_time`` where the message has none.
        topic: The channel's topic (checked against :func:`topic_schema`; ``None``: not).

    Returns:
        ``(tables, skipped)``: table name -> DataFrame, and the number of messages skipped.

    Raises:
        InvalidRecordError: The schema is damaged.
    """
    name = schema.name if schema is not None else ""
    fit = unfit_channel(topic, schema, encoding) is None
    if fit and isinstance(messages, MessageBatch) and encoding == PROTOBUF and name in _KNOWN:
        fast = _batch_tables(name, messages, dt_ns)
        if fast is not None:
            return fast, 0
    parsed, kept, skipped = parse_messages(schema, encoding, messages, topic)
    if unfit_channel(topic, schema, encoding) is not None:
        need = topic_schema(topic) if topic is not None else None
        return _empty_tables(need or name), skipped
    alone_checked = False
    while True:
        try:
            return _tables(name, encoding, parsed, kept, dt_ns), skipped
        except _BadMessages as exc:  # the decoder named the messages that do not fit: drop them
            bad = set(exc.indices)
        except Exception as exc:
            if alone_checked:  # every message decodes alone, not together: give up on the topic
                raise InvalidRecordError(
                    f"messages of schema {name!r} do not decode: {type(exc).__name__}: {exc}"
                ) from None
            alone_checked = True
            bad = set()
            for i, p in enumerate(parsed):  # keep the messages whose values decode alone
                try:
                    _tables(name, encoding, [p], [kept[i]], dt_ns)
                except Exception:
                    bad.add(i)
        parsed = [p for i, p in enumerate(parsed) if i not in bad]
        kept = [m for i, m in enumerate(kept) if i not in bad]
        skipped += len(bad)
