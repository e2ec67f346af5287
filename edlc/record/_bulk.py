"""Whole-chunk reading, compiled: MCAP chunk records and protobuf payloads to numpy arrays.

Two kernels replace the per-message Python work of reading a run:

* :func:`chunk_messages` walks the records of one decompressed chunk and returns the wanted
  messages as arrays (channel, times, where the payload is), for :func:`edlc.record.scan.scan`;
* :func:`decode_columns` parses the payloads of every message of one channel at once into
  :class:`~edlc.record._columns.Columns` (one array per field), for
  :func:`edlc.record.decode.decode_tables`.

Both are conservative: anything they do not read exactly as mcap and protobuf do (a schema or
channel record in a chunk that mcap does not parse to its end, a record cut short, a field of an
unexpected wire type, a varint longer than 10 bytes, a group, a field number 0) makes them give
up, and the caller reads that chunk or that topic the old way, message by message, with its
checks and error messages. So the kernels decide nothing about damaged data; they only make the
common, well-formed case fast.

Supported fields: every scalar number, bool, enum, string and bytes; repeated numbers, bools and
enums, packed (as proto3 writes them); repeated strings, bytes and messages, and singular messages
(a message field is decoded the same way, recursively; a singular one given twice, which protobuf
merges, is left to protobuf). Not supported (the topic is read message by message): ``sint32`` /
``sint64``, maps, unpacked repeated numbers.
"""

from __future__ import annotations

import functools
import io
from typing import Any

import numpy as np
from google.protobuf.descriptor import Descriptor, FieldDescriptor
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Schema

from edlc._jit import njit
from edlc.record._columns import Columns, FieldColumn, MessageBatch

__all__ = ["chunk_messages", "decode_columns", "gather"]

_MESSAGE, _SCHEMA, _CHANNEL = 0x05, 0x03, 0x04
_MAX_FIELD = 1 << 29


@njit(inline="always")
def _u64(buf: Any, pos: int) -> Any:
    v = np.uint64(0)
    for b in range(8):
        v |= np.uint64(buf[pos + b]) << np.uint64(8 * b)
    return v


@njit
def _chunk_records(
    buf: Any,
    want: Any,
    known: Any,
    lo: Any,
    hi: Any,
    bounded: bool,
    out: Any,
    times: Any,
    others: Any,
) -> tuple[int, int, int, int]:
    """Scan a chunk's records: ``(messages kept, stray messages, others, status)``.

    ``out[k] = (channel, sequence, payload start, payload end)``; ``times[k] = (log, publish)``;
    ``others[j] = (opcode, body start, length)`` of the schema and channel records. Status 1:
    give up (a record cut short or too short).
    """
    n = len(buf)
    pos: Any = 0
    k = 0
    stray = 0
    j = 0
    while pos < n:
        if pos + 9 > n:
            return k, stray, j, 1
        op = buf[pos]
        if buf[pos + 8] != 0 or buf[pos + 7] >= 0x40:  # a length beyond any file
            return k, stray, j, 1
        length = np.int64(_u64(buf, pos + 1))
        body = pos + 9
        if length > n - body:
            return k, stray, j, 1
        if op == _MESSAGE:
            if length < 22:
                return k, stray, j, 1
            channel = np.int64(buf[body]) | (np.int64(buf[body + 1]) << 8)
            if not known[channel]:
                stray += 1
            elif want[channel]:
                t = _u64(buf, body + 6)
                if t >= lo and (not bounded or t < hi):
                    out[k, 0] = channel
                    seq = np.int64(0)
                    for b in range(4):
                        seq |= np.int64(buf[body + 2 + b]) << (8 * b)
                    out[k, 1] = seq
                    out[k, 2] = body + 22
                    out[k, 3] = body + length
                    times[k, 0] = t
                    times[k, 1] = _u64(buf, body + 14)
                    k += 1
        elif op in (_SCHEMA, _CHANNEL):  # parsed by mcap (the caller), to check them
            others[j, 0] = op
            others[j, 1] = body
            others[j, 2] = length
            j += 1
        pos = body + length
    return k, stray, j, 0


@njit(inline="always")
def _copy(src: Any, start: Any, stop: Any, dst: Any, at: Any) -> None:
    """``dst[at:at + stop - start] = src[start:stop]``.

    A loop over views by a ``range`` index: numba's slice assignment, and indices it must check
    for wrap-around (``dst[p + shift]``), are not vectorised (8-13x slower, measured).
    """
    n = stop - start
    source = src[start:stop]
    target = dst[at : at + n]
    for k in range(n):
        target[k] = source[k]


@njit
def gather(buf: Any, spans: Any, out: Any) -> None:
    """Copy ``buf[a:b]`` for every ``(a, b)`` of ``spans``, one after the other, into ``out``."""
    o = 0
    for j in range(len(spans)):
        _copy(buf, spans[j, 0], spans[j, 1], out, o)
        o += spans[j, 1] - spans[j, 0]


def chunk_messages(
    data: bytes, want: np.ndarray, known: np.ndarray, lo: int, hi: int | None
) -> tuple[dict[int, MessageBatch], int] | None:
    """The wanted messages of one decompressed chunk, per channel; ``None``: read it with mcap.

    Args:
        data: The chunk's records, decompressed.
        want: Channel id -> wanted (``bool``, 65536 entries).
        known: Channel id -> in the summary (``bool``, 65536); other messages are strays.
        lo: Keep log times ``>= lo`` (``0 <= lo < 2**64``) ...
        hi: ... and ``< hi`` (``None``: no bound; ``0 <= hi < 2**64``).

    Returns:
        ``(channel id -> batch, stray messages)``, or ``None`` when the chunk holds records the
        kernel leaves to mcap (schemas, channels) or is not well formed.
    """
    buf = np.frombuffer(data, dtype=np.uint8)
    cap = len(buf) // 31 + 1  # the shortest message record is 31 bytes
    out = np.empty((cap, 4), dtype=np.int64)
    times = np.empty((cap, 2), dtype=np.uint64)
    others = np.empty((len(buf) // 9 + 1, 3), dtype=np.int64)
    k, stray, j, status = _chunk_records(
        buf, want, known, np.uint64(lo), np.uint64(hi or 0), hi is not None, out, times, others
    )
    if status or not all(_parses(data, *row) for row in others[:j].tolist()):
        return None
    out, times = out[:k], times[:k]
    batches: dict[int, MessageBatch] = {}
    channels = out[:, 0]
    present = np.unique(channels).tolist()
    for channel in present:
        if len(present) == 1:
            rows, when = out, times
        else:
            index = np.flatnonzero(channels == channel)
            rows, when = out[index], times[index]
        spans = np.ascontiguousarray(rows[:, 2:4])
        lengths = spans[:, 1] - spans[:, 0]
        offsets = np.zeros(len(rows) + 1, dtype=np.int64)
        np.cumsum(lengths, out=offsets[1:])
        payloads = np.empty(int(offsets[-1]), dtype=np.uint8)
        gather(buf, spans, payloads)
        batches[channel] = MessageBatch(
            channel,
            payloads,
            offsets,
            np.ascontiguousarray(when[:, 0]),
            np.ascontiguousarray(when[:, 1]),
            rows[:, 1].astype(np.uint32),
        )
    return batches, stray


def _parses(data: bytes, op: int, body: int, length: int) -> bool:
    """Whether mcap reads the schema or channel record at ``body`` as exactly ``length`` bytes.

    (:func:`mcap.stream_reader.breakup_chunk` parses them and goes on where the parse ended: a
    record that does not parse, or not to its end, is left to it.)
    """
    stream = ReadDataStream(io.BytesIO(data[body : body + length]))
    try:
        (Schema if op == _SCHEMA else Channel).read(stream)
    except Exception:
        return False
    return bool(stream.count == length)


# Field kinds of the decoder (by how they are encoded).
_SKIP, _VARINT, _F64, _F32, _LEN, _MSG, _RF32, _RF64, _RVARINT, _RLEN = range(10)
_WIDTH = {_RF32: 4, _RF64: 8}

_VARINT_TYPES = frozenset(
    (
        FieldDescriptor.TYPE_INT32,
        FieldDescriptor.TYPE_INT64,
        FieldDescriptor.TYPE_UINT32,
        FieldDescriptor.TYPE_UINT64,
        FieldDescriptor.TYPE_BOOL,
        FieldDescriptor.TYPE_ENUM,
    )
)
_F64_TYPES = frozenset(
    (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FIXED64, FieldDescriptor.TYPE_SFIXED64)
)
_F32_TYPES = frozenset(
    (FieldDescriptor.TYPE_FLOAT, FieldDescriptor.TYPE_FIXED32, FieldDescriptor.TYPE_SFIXED32)
)
_LEN_TYPES = frozenset((FieldDescriptor.TYPE_STRING, FieldDescriptor.TYPE_BYTES))
_FIXED_DTYPES: dict[int, np.dtype[Any]] = {
    FieldDescriptor.TYPE_DOUBLE: np.dtype("<f8"),
    FieldDescriptor.TYPE_FIXED64: np.dtype("<u8"),
    FieldDescriptor.TYPE_SFIXED64: np.dtype("<i8"),
    FieldDescriptor.TYPE_FLOAT: np.dtype("<f4"),
    FieldDescriptor.TYPE_FIXED32: np.dtype("<u4"),
    FieldDescriptor.TYPE_SFIXED32: np.dtype("<i4"),
}


def _kind(field: FieldDescriptor) -> int | None:
    t = field.type
    if field.is_repeated:
        if t in _F32_TYPES:
            return _RF32
        if t in _F64_TYPES:
            return _RF64
        if t in _VARINT_TYPES:
            return _RVARINT
        if t in _LEN_TYPES:
            return _RLEN
        if t == FieldDescriptor.TYPE_MESSAGE and not field.message_type.GetOptions().map_entry:
            return _RLEN
        return None
    if t in _VARINT_TYPES:
        return _VARINT
    if t in _F64_TYPES:
        return _F64
    if t in _F32_TYPES:
        return _F32
    if t in _LEN_TYPES:
        return _LEN
    if t == FieldDescriptor.TYPE_MESSAGE:
        return _MSG
    return None


Spec = tuple[np.ndarray, np.ndarray, tuple[FieldDescriptor, ...]]


@functools.cache
def _spec(descriptor: Descriptor) -> Spec | None:
    """``(kind by field number, slot by field number, fields by slot)``; ``None``: unsupported."""
    fields = tuple(sorted(descriptor.fields, key=lambda f: f.number))
    if not fields or fields[-1].number > 1024 or descriptor.full_name in _OPEN:
        return None  # (a message type that contains itself is left to protobuf)
    _OPEN.add(descriptor.full_name)
    try:
        return _spec_of(descriptor, fields)
    finally:
        _OPEN.discard(descriptor.full_name)


_OPEN: set[str] = set()


def _spec_of(descriptor: Descriptor, fields: tuple[FieldDescriptor, ...]) -> Spec | None:
    kinds = np.zeros(fields[-1].number + 1, dtype=np.int64)
    slots = np.zeros(fields[-1].number + 1, dtype=np.int64)
    for slot, field in enumerate(fields):
        kind = _kind(field)
        if kind is None:
            return None
        if field.type == FieldDescriptor.TYPE_MESSAGE and _spec(field.message_type) is None:
            return None
        kinds[field.number] = kind
        slots[field.number] = slot
    return kinds, slots, fields


@njit(inline="always")
def _varint(buf: Any, pos: Any, end: Any) -> tuple[Any, Any]:
    """``(value, next position)``; next position -1: cut off or longer than 10 bytes."""
    v = np.uint64(0)
    shift = 0
    while pos < end:
        b = buf[pos]
        pos += 1
        if shift == 63 and b > 1:
            return v, -1
        v |= np.uint64(b & 0x7F) << np.uint64(shift)
        if b < 0x80:
            return v, pos
        shift += 7
        if shift > 63:
            return v, -1
    return v, -1


@njit
def _decode(
    buf: Any,
    offsets: Any,
    kinds: Any,
    slots: Any,
    fill: bool,
    scalars: Any,
    spans: Any,
    counts: Any,
    base: Any,
    fixed: Any,
    varints: Any,
    strings: Any,
) -> int:
    """Parse every payload (``fill`` False: scalars and counts; True: repeated elements).

    Returns 0, or 1 + the index of the first message it leaves to protobuf.
    """
    nk = len(kinds)
    for i in range(len(offsets) - 1):
        pos = offsets[i]
        end = offsets[i + 1]
        while pos < end:
            tag, pos = _varint(buf, pos, end)
            if pos < 0:
                return i + 1
            number = np.int64(tag >> np.uint64(3))
            wire = np.int64(tag & np.uint64(7))
            if tag >> np.uint64(3) >= np.uint64(_MAX_FIELD) or number == 0:
                return i + 1
            kind = kinds[number] if number < nk else _SKIP
            slot = slots[number] if number < nk else 0
            if kind == _SKIP:  # an unknown field: skip it by its wire type
                if wire == 0:
                    _, pos = _varint(buf, pos, end)
                    if pos < 0:
                        return i + 1
                elif wire == 1:
                    pos += 8
                elif wire == 5:
                    pos += 4
                elif wire == 2:
                    size, pos = _varint(buf, pos, end)
                    if pos < 0 or size > np.uint64(end - pos):
                        return i + 1
                    pos += np.int64(size)
                else:
                    return i + 1
                if pos > end:
                    return i + 1
            elif kind == _VARINT:
                if wire != 0:
                    return i + 1
                value, pos = _varint(buf, pos, end)
                if pos < 0:
                    return i + 1
                if not fill:
                    scalars[i, slot] = np.int64(value)
            elif kind in (_F64, _F32):
                width = 8 if kind == _F64 else 4
                if wire != (1 if kind == _F64 else 5) or pos + width > end:
                    return i + 1
                if not fill:
                    v = np.uint64(0)
                    for b in range(width):
                        v |= np.uint64(buf[pos + b]) << np.uint64(8 * b)
                    scalars[i, slot] = np.int64(v)
                pos += width
            else:  # length-delimited: strings, bytes and every repeated field
                if wire != 2:
                    return i + 1
                size, pos = _varint(buf, pos, end)
                if pos < 0 or size > np.uint64(end - pos):
                    return i + 1
                stop = pos + np.int64(size)
                if kind in (_LEN, _MSG):
                    if not fill:
                        if kind == _MSG and counts[i, slot]:  # given twice: protobuf merges
                            return i + 1
                        spans[i, slot, 0] = pos
                        spans[i, slot, 1] = stop
                        counts[i, slot] = 1
                elif kind in (_RF32, _RF64):
                    width = 4 if kind == _RF32 else 8
                    if (stop - pos) % width:
                        return i + 1
                    if fill:
                        o = base[i, slot]
                        _copy(buf, pos, stop, fixed, o)
                        base[i, slot] = o + (stop - pos)
                    else:
                        counts[i, slot] += (stop - pos) // width
                elif kind == _RVARINT:
                    p = pos
                    o = base[i, slot]
                    while p < stop:
                        value, p = _varint(buf, p, stop)
                        if p < 0:
                            return i + 1
                        if fill:
                            varints[o] = np.int64(value)
                        o += 1
                    if fill:
                        base[i, slot] = o
                    else:
                        counts[i, slot] += o - base[i, slot]
                else:  # _RLEN
                    if fill:
                        o = base[i, slot]
                        strings[o, 0] = pos
                        strings[o, 1] = stop
                        base[i, slot] = o + 1
                    else:
                        counts[i, slot] += 1
                pos = stop
        if pos != end:
            return i + 1
    return 0


def _varint_values(raw: np.ndarray, field: FieldDescriptor) -> np.ndarray:
    """Varints (their 64 bits in ``int64``) as the field's values, as protobuf reads them."""
    t = field.type
    out: np.ndarray = raw
    if t == FieldDescriptor.TYPE_BOOL:
        out = raw != 0
    elif t in (FieldDescriptor.TYPE_INT32, FieldDescriptor.TYPE_ENUM):
        out = (raw & 0xFFFFFFFF).astype(np.uint32).view(np.int32).astype(np.int64)
    elif t == FieldDescriptor.TYPE_UINT32:
        out = raw & 0xFFFFFFFF
    elif t == FieldDescriptor.TYPE_UINT64:
        out = raw.view(np.uint64)
    return out


def _fixed_scalars(raw: np.ndarray, field: FieldDescriptor) -> np.ndarray:
    dtype = _FIXED_DTYPES[field.type]
    out: np.ndarray = raw.view(dtype) if dtype.itemsize == 8 else raw.astype(np.uint32).view(dtype)
    return out


def decode_columns(batch: MessageBatch, descriptor: Descriptor) -> Columns | None:
    """Every field of every payload of ``batch`` as columns; ``None``: parse them with protobuf.

    ``None`` when the message type has a field the kernel does not read, or when some payload
    is not encoded the way the kernel reads (see the module), or is damaged. A nested repeated
    message field (``TeacherMessages.messages``) is decoded too: its column is the
    :class:`~edlc.record._columns.Columns` of the items (see :meth:`Columns.items`).
    """
    spec = _spec(descriptor)
    if spec is None:
        return None
    kinds, slots, fields = spec
    n, width = len(batch), len(fields)
    offsets = np.ascontiguousarray(batch.offsets, dtype=np.int64)
    scalars = np.zeros((n, width), dtype=np.int64)
    spans = np.zeros((n, width, 2), dtype=np.int64)
    counts = np.zeros((n, width), dtype=np.int64)
    base = np.zeros((n, width), dtype=np.int64)
    empty8 = np.zeros(0, dtype=np.uint8)
    empty64 = np.zeros(0, dtype=np.int64)
    empty2 = np.zeros((0, 2), dtype=np.int64)
    data = batch.data
    if _decode(data, offsets, kinds, slots, False, scalars, spans, counts, base, empty8,
               empty64, empty2):  # fmt: skip
        return None
    totals = counts.sum(axis=0)
    regions: dict[int, tuple[int, int]] = {}  # slot -> (start, end) in its kind's buffer
    used = {_RF32: 0, _RVARINT: 0, _RLEN: 0}
    for slot, field in enumerate(fields):
        kind = int(kinds[field.number])
        if kind not in (_RF32, _RF64, _RVARINT, _RLEN):
            continue
        key = _RF32 if kind in _WIDTH else kind
        size = int(totals[slot]) * _WIDTH.get(kind, 1)
        start = -(-used[key] // 8) * 8  # fixed-width regions aligned to 8 bytes
        regions[slot] = (start, start + size)
        column = counts[:, slot] * _WIDTH.get(kind, 1)
        base[:, slot] = start + np.cumsum(column) - column
        used[key] = start + size
    fixed = np.zeros(used[_RF32], dtype=np.uint8)
    varints = np.zeros(used[_RVARINT], dtype=np.int64)
    strings = np.zeros((used[_RLEN], 2), dtype=np.int64)
    if regions and _decode(
        data, offsets, kinds, slots, True, scalars, spans, counts, base, fixed, varints, strings
    ):  # pragma: no cover - the first pass read every payload
        return None
    out: dict[str, FieldColumn] = {}
    items: dict[str, Columns] = {}
    for slot, field in enumerate(fields):
        kind = int(kinds[field.number])
        if kind == _VARINT:
            values = _varint_values(scalars[:, slot], field)
        elif kind in (_F64, _F32):
            values = _fixed_scalars(scalars[:, slot], field)
        elif kind == _LEN:
            values = spans[:, slot, :]
        elif kind == _MSG:  # checked (protobuf refuses a damaged one), not decoded for tables
            values = spans[:, slot, :]
            present = values[counts[:, slot] > 0]
            if (
                len(present)
                and decode_columns(_sub_batch(batch, present), field.message_type) is None
            ):
                return None
        else:
            a, b = regions[slot]
            if kind in _WIDTH:
                values = fixed[a:b].view(_FIXED_DTYPES[field.type])
            elif kind == _RVARINT:
                values = _varint_values(varints[a:b], field)
            else:
                values = strings[a:b]
                if field.type == FieldDescriptor.TYPE_MESSAGE:
                    sub = _sub_batch(batch, values)
                    nested = decode_columns(sub, field.message_type)
                    if nested is None:
                        return None
                    items[field.name] = nested
        out[field.name] = FieldColumn(field, values, counts[:, slot] if kind > _MSG else None)
    columns = Columns(batch, out, items)
    try:  # proto3 strings must be UTF-8: protobuf refuses the message otherwise
        for field in fields:
            if field.type == FieldDescriptor.TYPE_STRING:
                columns.strings(field.name)
    except UnicodeDecodeError:
        return None
    return columns


def _sub_batch(batch: MessageBatch, spans: np.ndarray) -> MessageBatch:
    """The items of a repeated message field, as a batch of their own."""
    lengths = spans[:, 1] - spans[:, 0]
    offsets = np.zeros(len(spans) + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    data = np.empty(int(offsets[-1]), dtype=np.uint8)
    gather(batch.data, np.ascontiguousarray(spans), data)
    n = len(spans)
    zeros = np.zeros(n, dtype=np.uint64)
    return MessageBatch(batch.channel_id, data, offsets, zeros, zeros, zeros.astype(np.uint32))
