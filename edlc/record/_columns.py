"""The messages of one channel as arrays, and their fields decoded as columns (no numba here).

:class:`MessageBatch` holds the messages of one channel the way :mod:`edlc.record._bulk` reads
them out of whole chunks: one byte buffer with every payload, their offsets, and the log times.
It is a ``Sequence`` of :class:`mcap.records.Message` too (made on access), so code written for
lists of messages reads it unchanged.

:class:`Columns` is what :func:`edlc.record._bulk.decode_columns` makes of a batch: every field
of every message at once, scalars as one array per field and repeated fields as their elements
concatenated with a count per message. The table builders of :mod:`edlc.record.decode` accept it
in place of a list of parsed protobuf messages, and give the same frames (same values, dtypes
and errors: a value that does not fit its column raises ``OverflowError`` as numpy does).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from google.protobuf.descriptor import FieldDescriptor
from mcap.records import Message

__all__ = ["Columns", "FieldColumn", "MessageBatch"]


class MessageBatch(Sequence[Message]):
    """The messages of one channel, in file order: payloads in one buffer, times as arrays.

    Attributes:
        channel_id: The channel.
        data: Every payload, one after the other (``uint8``).
        offsets: Payload ``i`` is ``data[offsets[i]:offsets[i + 1]]`` (``int64``, n + 1).
        log_time: Log time of each message (``uint64``, ns).
        publish_time: Publish time of each message (``uint64``).
        sequence: Sequence number of each message (``uint32``).
    """

    __slots__ = ("channel_id", "data", "log_time", "offsets", "publish_time", "sequence")

    def __init__(
        self,
        channel_id: int,
        data: np.ndarray,
        offsets: np.ndarray,
        log_time: np.ndarray,
        publish_time: np.ndarray,
        sequence: np.ndarray,
    ) -> None:
        self.channel_id = channel_id
        self.data = data
        self.offsets = offsets
        self.log_time = log_time
        self.publish_time = publish_time
        self.sequence = sequence

    @classmethod
    def from_messages(cls, channel_id: int, messages: Sequence[Message]) -> MessageBatch:
        """A batch of messages read one by one (a streamed file, a chunk read by mcap)."""
        n = len(messages)
        lengths = np.fromiter((len(m.data) for m in messages), np.int64, n)
        offsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(lengths, out=offsets[1:])
        data = np.frombuffer(b"".join(m.data for m in messages), dtype=np.uint8)
        return cls(
            channel_id,
            data,
            offsets,
            np.fromiter((m.log_time for m in messages), np.uint64, n),
            np.fromiter((m.publish_time for m in messages), np.uint64, n),
            np.fromiter((m.sequence for m in messages), np.uint32, n),
        )

    @classmethod
    def concat(cls, channel_id: int, parts: Sequence[MessageBatch]) -> MessageBatch:
        """One batch of several, in order."""
        if len(parts) == 1:
            return parts[0]
        if not parts:
            return cls.from_messages(channel_id, [])
        sizes = np.array([len(p.data) for p in parts], dtype=np.int64)
        shift = np.cumsum(sizes) - sizes
        offsets = np.concatenate(
            [np.zeros(1, np.int64)] + [p.offsets[1:] + s for p, s in zip(parts, shift, strict=True)]
        )
        return cls(
            channel_id,
            np.concatenate([p.data for p in parts]),
            offsets,
            np.concatenate([p.log_time for p in parts]),
            np.concatenate([p.publish_time for p in parts]),
            np.concatenate([p.sequence for p in parts]),
        )

    def take(self, keep: np.ndarray) -> MessageBatch:
        """The messages where ``keep`` (a boolean mask) is true."""
        index = np.flatnonzero(keep)
        lengths = (self.offsets[1:] - self.offsets[:-1])[index]
        offsets = np.zeros(len(index) + 1, dtype=np.int64)
        np.cumsum(lengths, out=offsets[1:])
        starts = self.offsets[:-1][index]
        rows = np.repeat(starts - offsets[:-1], lengths) + np.arange(int(offsets[-1]))
        return MessageBatch(
            self.channel_id,
            self.data[rows],
            offsets,
            self.log_time[index],
            self.publish_time[index],
            self.sequence[index],
        )

    def __len__(self) -> int:
        return len(self.log_time)

    def _message(self, i: int) -> Message:
        a, b = int(self.offsets[i]), int(self.offsets[i + 1])
        return Message(
            channel_id=self.channel_id,
            log_time=int(self.log_time[i]),
            data=self.data[a:b].tobytes(),
            publish_time=int(self.publish_time[i]),
            sequence=int(self.sequence[i]),
        )

    @overload
    def __getitem__(self, i: int) -> Message: ...
    @overload
    def __getitem__(self, i: slice) -> list[Message]: ...
    def __getitem__(self, i: int | slice) -> Message | list[Message]:
        if isinstance(i, slice):
            return [self._message(j) for j in range(*i.indices(len(self)))]
        n = len(self)
        if not -n <= i < n:
            raise IndexError(i)
        return self._message(i % n)

    def __iter__(self) -> Iterator[Message]:
        return (self._message(i) for i in range(len(self)))

    def payload_bytes(self) -> int:
        """Total bytes of the payloads."""
        return int(self.offsets[-1])


_INT_RANGES = {
    np.dtype(np.int8): (-(2**7), 2**7 - 1),
    np.dtype(np.int16): (-(2**15), 2**15 - 1),
    np.dtype(np.int32): (-(2**31), 2**31 - 1),
    np.dtype(np.int64): (-(2**63), 2**63 - 1),
    np.dtype(np.uint8): (0, 2**8 - 1),
    np.dtype(np.uint16): (0, 2**16 - 1),
    np.dtype(np.uint32): (0, 2**32 - 1),
    np.dtype(np.uint64): (0, 2**64 - 1),
}


def _fit(values: np.ndarray, dtype: Any) -> np.ndarray:
    """``values`` as ``dtype``, raising ``OverflowError`` as numpy does for a Python int."""
    target = np.dtype(dtype)
    if values.dtype == target:
        return values
    if target in _INT_RANGES and values.dtype.kind in "iu" and len(values):
        lo, hi = _INT_RANGES[target]
        if int(values.min()) < lo or int(values.max()) > hi:
            raise OverflowError(f"a value does not fit {target}")
    return values.astype(target)


@dataclass(frozen=True)
class FieldColumn:
    """One decoded field: its values (scalars: one per message; repeated: concatenated).

    Attributes:
        field: The field's descriptor.
        values: Numbers as numpy arrays; strings and bytes as ``(start, end)`` rows into the
            batch's buffer (``int64``, shape ``(k, 2)``).
        counts: Elements per message (repeated fields; ``None`` for scalars).
    """

    field: FieldDescriptor
    values: np.ndarray
    counts: np.ndarray | None


class Columns:
    """The fields of every message of a :class:`MessageBatch`, decoded at once.

    Accepted by the table builders of :mod:`edlc.record.decode` in place of a sequence of parsed
    messages; it answers the same questions (``scalars``, ``arrays``, ``lengths``, ``strings``).
    """

    def __init__(
        self,
        batch: MessageBatch,
        fields: dict[str, FieldColumn],
        nested: dict[str, Columns] | None = None,
    ) -> None:
        self.batch = batch
        self.fields = fields
        self.nested = nested or {}
        self._texts: dict[bytes, str] = {}
        self._strings: dict[str, np.ndarray] = {}

    def __len__(self) -> int:
        return len(self.batch)

    def __bool__(self) -> bool:
        return len(self.batch) > 0

    def scalars(self, name: str, dtype: Any) -> np.ndarray:
        """The value of a scalar field in every message, as ``dtype``."""
        column = self.fields[name]
        if column.field.type in (FieldDescriptor.TYPE_STRING, FieldDescriptor.TYPE_BYTES):
            return np.array(self.strings(name), dtype=dtype)
        return _fit(column.values, dtype)

    def arrays(self, name: str, dtype: Any) -> np.ndarray:
        """The elements of a repeated field, all messages concatenated, as ``dtype``."""
        return _fit(self.fields[name].values, dtype)

    def items(self, name: str) -> Columns:
        """The items of a repeated message field, every message's in order, as columns."""
        return self.nested[name]

    def lengths(self, name: str) -> np.ndarray:
        """Elements per message of a repeated field (``int64``)."""
        counts = self.fields[name].counts
        assert counts is not None  # a repeated field always has its counts
        return counts

    def gather(self, spans: np.ndarray) -> bytes:
        """The bytes ``data[a:b]`` of every ``(a, b)`` in ``spans``, one after the other."""
        from edlc.record._bulk import gather  # numba: columns come from it anyway

        data = self.batch.data
        if len(spans) and (spans[1:, 0] == spans[:-1, 1]).all():  # one run: a slice
            return data[spans[0, 0] : spans[-1, 1]].tobytes()
        out = np.empty(int((spans[:, 1] - spans[:, 0]).sum()), dtype=np.uint8)
        gather(data, np.ascontiguousarray(spans, dtype=np.int64), out)
        return out.tobytes()

    def _decode(self, raw: bytes) -> str:
        text = self._texts.get(raw)
        if text is None:
            if len(self._texts) >= 65536:
                self._texts.clear()
            text = self._texts[raw] = raw.decode()  # invalid UTF-8 raises, as protobuf would
        return text

    def _raw(self, name: str) -> tuple[list[bytes], np.ndarray | None]:
        """The field's byte strings: ``(values, None)``, or ``(distinct values, index of each)``.

        Strings of one length (addresses, frame ids, node ids) are told apart in numpy by a
        hash of their bytes, checked against the bytes themselves.
        """
        spans = self.fields[name].values
        data = self.batch.data
        lengths = spans[:, 1] - spans[:, 0]
        n = int(lengths[0]) if len(lengths) else 0
        if len(spans) > 16 and n <= 256 and (lengths == n).all():
            rows = data[spans[:, :1] + np.arange(n)]
            h = np.zeros(len(rows), dtype=np.uint64)
            for j in range(n):  # FNV-1a over the columns (uint64 arithmetic wraps)
                h = (h ^ rows[:, j]) * np.uint64(0x100000001B3)
            _, first, inverse = np.unique(h, return_index=True, return_inverse=True)
            inverse = inverse.reshape(-1)
            if (rows[first][inverse] == rows).all():
                return [rows[k].tobytes() for k in first.tolist()], inverse
        return [data[a:b].tobytes() for a, b in spans.tolist()], None

    def strings(self, name: str) -> np.ndarray:
        """A string field (scalar: one per message; repeated: every element) as ``str`` objects."""
        done = self._strings.get(name)
        if done is None:
            raw, inverse = self._raw(name)
            values: list[Any] = raw
            if self.fields[name].field.type != FieldDescriptor.TYPE_BYTES:
                values = [self._decode(b) for b in raw]
            done = np.array([*values, None], dtype=object)[:-1]
            if inverse is not None:
                done = done[inverse]
            self._strings[name] = done
        return done.copy()
