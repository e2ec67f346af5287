"""A chunked MCAP writer with a cheap ``add_message``: the bytes of ``mcap.writer.Writer``.

:class:`ChunkedWriter` writes exactly the file that ``mcap.writer.Writer(stream, chunk_size,
compression)`` writes with its other options at their defaults (chunks, every index, statistics,
summary offsets, repeated schemas and channels, summary CRC on, data-section CRC off): the same
records in the same order, the same chunk boundaries, message indexes, summary and CRCs (the tests
compare the two writers byte for byte). The records other than messages are mcap's own record
classes.

What differs is the cost. mcap builds a ``Message`` object, writes it field by field into the
chunk and keeps its message index as a list of tuples; here one ``struct`` call packs the record's
header, the chunk is a plain ``BytesIO`` and the message index of a channel is a flat list of ints,
packed into its record only when the chunk is closed.

And the compression of a chunk that filled up (and of a deferred attachment,
:meth:`ChunkedWriter.add_attachment_later`) runs in a background thread (zstd and lz4 release the
GIL) while the caller goes on filling the next chunk. The records are still written in the order of
the calls: every write to the stream first writes what the background produced before it, and
:meth:`~ChunkedWriter.flush` waits for everything, so a flush is a crash-safe point as before.
"""

from __future__ import annotations

import struct
import threading
import zlib
from collections.abc import Callable
from io import BufferedWriter, BytesIO, RawIOBase
from typing import IO, Any

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC, CompressionType

__all__ = ["ChunkedWriter"]

_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
"""Opcode, record length, channel id, sequence, log time, publish time (then the data)."""
_MESSAGE_FIXED = 2 + 4 + 8 + 8
_HEAD_BYTES = _MESSAGE_HEAD.size
_INDEX_HEAD = struct.Struct("<BQHI")
"""Opcode, record length, channel id, byte length of the (log time, offset) pairs."""
_CHUNK_HEAD = struct.Struct("<BQQQQI")
"""Opcode, record length, start time, end time, uncompressed size and CRC (then the compression
name, the data length and the data)."""
_FOOTER_CRC_HEAD = struct.Struct("<BQQQ")
_IN_FLIGHT = 2
"""Background jobs (chunks, attachments) running at most at once: memory stays bounded."""


def _compress(kind: CompressionType, data: bytes) -> tuple[str, bytes]:
    """``(compression name, chunk data)`` as mcap's writer compresses a chunk."""
    if kind == CompressionType.ZSTD:
        import zstandard

        return "zstd", zstandard.compress(data)
    if kind == CompressionType.LZ4:
        import lz4.frame  # type: ignore[import-untyped]

        return "lz4", lz4.frame.compress(data)
    return "", data


def _record_bytes(record: McapRecord) -> bytes:
    """The encoding of one record (mcap's own ``write``)."""
    builder = RecordBuilder()
    record.write(builder)
    data: bytes = builder.end()
    return data


def _chunk_record(
    compression: str, data: bytes, start_time: int, end_time: int, size: int, crc: int
) -> list[bytes]:
    """The parts of a Chunk record (mcap's ``Chunk.write``, without copying the data)."""
    name = compression.encode()
    length = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(data)
    head = _CHUNK_HEAD.pack(Opcode.CHUNK, length, start_time, end_time, size, crc)
    return [head, struct.pack("<I", len(name)), name, struct.pack("<Q", len(data)), data]


def _message_index(channel_id: int, pairs: list[int]) -> bytes:
    """A Message Index record from the flat ``[log_time, offset, log_time, offset, ...]``."""
    size = 8 * len(pairs)
    head = _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + size, channel_id, size)
    return head + struct.pack(f"<{len(pairs)}Q", *pairs)


class _Background:
    """A value computed in a daemon thread, then handed to ``write`` (in the caller's thread)."""

    def __init__(self, produce: Callable[[], Any], write: Callable[[Any], None]) -> None:
        self._produce, self._write = produce, write
        self._result: Any = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="edlc-mcap", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            self._result = self._produce()
        except BaseException as exc:  # handed to the caller in finish()
            self._error = exc
        finally:
            del self._produce  # and with it its input (a chunk's raw bytes)

    def finish(self) -> None:
        """Wait for the value and write it (re-raising what the thread raised)."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        self._write(self._result)


class _Chunk:
    """The chunk being filled: its records, its time range and its message indexes."""

    def __init__(self) -> None:
        self.buffer = BytesIO()
        self.messages = 0
        self.start_time = 0
        self.end_time = 0
        self.indexes: dict[int, list[int]] = {}  # channel id -> [log_time, offset, ...]

    def reset(self) -> None:
        """Empty it (after it was written)."""
        self.buffer = BytesIO()
        self.messages = self.start_time = self.end_time = 0
        self.indexes = {}


class ChunkedWriter:
    """Writes an MCAP file byte for byte like ``mcap.writer.Writer`` (see the module docstring).

    Args:
        output: A writable binary stream (a ``RawIOBase`` is wrapped in a ``BufferedWriter``, as
            mcap does).
        chunk_size: A chunk is closed after the record that makes it larger than this (bytes,
            uncompressed).
        compression: mcap's ``CompressionType`` of the chunks.
        background: Compress full chunks and deferred attachments in a background thread
            (the bytes are the same either way).
    """

    def __init__(
        self,
        output: IO[Any],
        chunk_size: int = 1024 * 1024,
        compression: CompressionType = CompressionType.ZSTD,
        background: bool = True,
    ) -> None:
        self._stream: IO[Any] = BufferedWriter(output) if isinstance(output, RawIOBase) else output
        self._chunk_size = chunk_size
        self._compression = compression
        self._background = background
        self._pending: list[_Background] = []  # in the order their records go into the file
        self._chunk = _Chunk()
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._message_counts: dict[int, int] = {}  # in order of each channel's first message
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []

    # -------------------------------------------------------------------------- data section
    def start(self, profile: str = "", library: str = "") -> None:
        """Write the magic and the Header record."""
        self._stream.write(MCAP0_MAGIC)
        self._stream.write(_record_bytes(Header(profile, library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a schema (written into the current chunk); its id."""
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._add_to_chunk(_record_bytes(schema))
        return schema.id

    def register_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: dict[str, str] | None = None,
    ) -> int:
        """Add a channel (written into the current chunk); its id."""
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata or {}),
        )
        self._channels.append(channel)
        self._add_to_chunk(_record_bytes(channel))
        return channel.id

    def _add_to_chunk(self, record: bytes) -> None:
        self._chunk.buffer.write(record)
        self._maybe_close_chunk()

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        """Add a message record to the current chunk (closed when it grows past the size)."""
        chunk = self._chunk
        buffer = chunk.buffer
        # Start times: the first message's, then the least; end times: the greatest (from 0).
        if log_time < self._start_time or not self._message_count:
            self._start_time = log_time
        if log_time > self._end_time:
            self._end_time = log_time
        if log_time < chunk.start_time or not chunk.messages:
            chunk.start_time = log_time
        if log_time > chunk.end_time:
            chunk.end_time = log_time
        counts = self._message_counts
        counts[channel_id] = counts.get(channel_id, 0) + 1
        self._message_count += 1
        chunk.messages += 1
        pairs = chunk.indexes.get(channel_id)
        if pairs is None:
            pairs = chunk.indexes[channel_id] = []
        pairs += (log_time, buffer.tell())
        buffer.write(
            _MESSAGE_HEAD.pack(
                Opcode.MESSAGE,
                _MESSAGE_FIXED + len(data),
                channel_id,
                sequence,
                log_time,
                publish_time,
            )
        )
        buffer.write(data)
        if buffer.tell() > self._chunk_size:
            self._close_chunk(self._background)

    def add_messages(self, messages: list[tuple[int, int, Any, int, int]]) -> None:
        """Add message records as :meth:`add_message` would one by one (the same bytes).

        Args:
            messages: ``(channel_id, log_time, data, publish_time, sequence)`` each, in order;
                ``data`` any bytes-like object.
        """
        if not messages:
            return
        head, fixed, opcode = _MESSAGE_HEAD.pack, _MESSAGE_FIXED, Opcode.MESSAGE
        parts: list[Any] = []
        ends = np.empty(len(messages), np.int64)
        channel_ids = np.empty(len(messages), np.int64)
        log_times = np.empty(len(messages), np.int64)
        total = 0
        for j, (channel_id, log_time, data, publish_time, sequence) in enumerate(messages):
            size = len(data)
            parts.append(head(opcode, fixed + size, channel_id, sequence, log_time, publish_time))
            parts.append(data)
            total += _HEAD_BYTES + size
            ends[j] = total
            channel_ids[j] = channel_id
            log_times[j] = log_time
        self._add_records(memoryview(b"".join(parts)), ends, channel_ids, log_times)

    def _add_records(
        self,
        records: memoryview,
        ends: np.ndarray,
        channel_ids: np.ndarray,
        log_times: np.ndarray,
    ) -> None:
        """Message records one after the other (record ``i`` ends at ``ends[i]``), chunked.

        As :meth:`add_message` chunks them: a chunk is closed after the record that takes it
        past the chunk size.
        """
        lo, pos, n = 0, 0, len(ends)
        while lo < n:
            room = self._chunk_size - self._chunk.buffer.tell()
            last = int(np.searchsorted(ends, pos + room, side="right"))  # first to end past it
            hi = min(last + 1, n)
            self._add_run(records, ends, channel_ids, log_times, lo, hi, pos)
            pos, lo = int(ends[hi - 1]), hi
            if last < n:
                self._close_chunk(self._background)

    def _add_run(
        self,
        records: memoryview,
        ends: np.ndarray,
        channel_ids: np.ndarray,
        log_times: np.ndarray,
        lo: int,
        hi: int,
        pos: int,
    ) -> None:
        """Records ``lo .. hi - 1`` (from ``pos`` in ``records``) into the current chunk."""
        chunk = self._chunk
        times = log_times[lo:hi]
        channels = channel_ids[lo:hi]
        starts = np.empty(hi - lo, np.int64)
        starts[0] = pos
        starts[1:] = ends[lo : hi - 1]
        starts += chunk.buffer.tell() - pos
        first, last = int(times.min()), int(times.max())
        if first < self._start_time or not self._message_count:
            self._start_time = first
        self._end_time = max(self._end_time, last)
        if first < chunk.start_time or not chunk.messages:
            chunk.start_time = first
        chunk.end_time = max(chunk.end_time, last)
        ids, where, counts = np.unique(channels, return_index=True, return_counts=True)
        message_counts = self._message_counts
        for k in np.argsort(where, kind="stable").tolist():  # in the order of first appearance
            channel_id, mine = int(ids[k]), channels == ids[k]
            message_counts[channel_id] = message_counts.get(channel_id, 0) + int(counts[k])
            pairs = np.empty((int(counts[k]), 2), np.int64)
            pairs[:, 0] = times[mine]
            pairs[:, 1] = starts[mine]
            index = chunk.indexes.get(channel_id)
            if index is None:
                index = chunk.indexes[channel_id] = []
            index += pairs.ravel().tolist()
        self._message_count += hi - lo
        chunk.messages += hi - lo
        chunk.buffer.write(records[pos : int(ends[hi - 1])])

    def _write_pending(self, keep: int = 0) -> None:
        """Write what the background threads produced (before anything else is written).

        Args:
            keep: Leave the newest ``keep`` jobs running (the older ones are waited for).
        """
        while len(self._pending) > keep:
            self._pending.pop(0).finish()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a Metadata record (outside chunks) and index it."""
        self._write_pending()
        offset = self._stream.tell()
        record = _record_bytes(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))
        self._stream.write(record)

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        """Write an Attachment record (outside chunks) and index it."""
        self._write_pending()
        self._write_attachment(create_time, log_time, name, media_type, data)

    def _write_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        offset = self._stream.tell()
        attachment = Attachment(
            create_time=create_time, log_time=log_time, name=name, media_type=media_type, data=data
        )
        record = _record_bytes(attachment)
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=offset,
                length=len(record),
                create_time=create_time,
                log_time=log_time,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )
        self._stream.write(record)

    def add_attachment_later(
        self,
        create_time: int,
        log_time: int,
        name: str,
        media_type: str,
        produce: Callable[[], bytes],
    ) -> None:
        """An attachment whose data ``produce()`` makes (in the background, when enabled).

        It is written where :meth:`add_attachment` would have written it: before any record of a
        later call (a chunk closed later, metadata, another attachment).
        """

        def write(data: bytes) -> None:
            self._write_attachment(create_time, log_time, name, media_type, data)

        if self._background:
            self._write_pending(keep=_IN_FLIGHT - 1)
            self._pending.append(_Background(produce, write))
        else:
            self.add_attachment(create_time, log_time, name, media_type, produce())

    def _maybe_close_chunk(self) -> None:
        if self._chunk.buffer.tell() > self._chunk_size:
            self._close_chunk(self._background)

    def _close_chunk(self, background: bool = False) -> None:
        """Write the chunk and its message indexes (nothing when it holds no message).

        With ``background``, it is compressed in a thread and written by the next write.
        """
        chunk = self._chunk
        if not chunk.messages:
            return
        raw = chunk.buffer.getvalue()
        size, times, indexes = len(raw), (chunk.start_time, chunk.end_time), chunk.indexes
        chunk.reset()
        kind = self._compression

        def produce() -> tuple[str, bytes, int]:
            return (*_compress(kind, raw), zlib.crc32(raw))

        def write(result: tuple[str, bytes, int]) -> None:
            self._write_chunk(size, times, indexes, *result)

        if background and kind != CompressionType.NONE:
            self._write_pending(keep=_IN_FLIGHT - 1)
            self._pending.append(_Background(produce, write))
        else:
            self._write_pending()
            write(produce())

    def _write_chunk(
        self,
        size: int,
        times: tuple[int, int],
        indexes: dict[int, list[int]],
        compression: str,
        data: bytes,
        crc: int,
    ) -> None:
        """Write a Chunk record and its Message Index records; remember its Chunk Index."""
        stream = self._stream
        chunk_start = stream.tell()
        record = _chunk_record(compression, data, *times, size, crc)
        chunk_length = sum(len(part) for part in record)
        index_start = chunk_start + chunk_length
        offsets: dict[int, int] = {}
        records = []
        length = 0
        for channel_id, pairs in indexes.items():
            offsets[channel_id] = index_start + length
            records.append(_message_index(channel_id, pairs))
            length += len(records[-1])
        stream.write(b"".join(record[:-1]))
        stream.write(data)
        stream.write(b"".join(records))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=times[0],
                message_end_time=times[1],
                chunk_start_offset=chunk_start,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=length,
                compression=compression,
                compressed_size=len(data),
                uncompressed_size=size,
            )
        )

    def flush(self) -> None:
        """Write everything (the chunk in progress too, if it holds a message); flush the stream."""
        self._write_pending()
        self._close_chunk()
        self._stream.flush()

    # ------------------------------------------------------------------------------ summary
    def finish(self) -> None:
        """Close the chunk, write Data End, the summary, the footer and the closing magic.

        The stream is not closed.
        """
        self._write_pending()
        self._close_chunk()
        stream = self._stream
        stream.write(_record_bytes(DataEnd(0)))
        summary_start = stream.tell()
        groups: list[tuple[Opcode, list[Any]]] = [
            (Opcode.SCHEMA, self._schemas),
            (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, [self._statistics()]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ]
        parts: list[bytes] = []
        offsets: list[SummaryOffset] = []
        length = 0
        for opcode, records in groups:
            group = b"".join(_record_bytes(r) for r in records)
            offsets.append(SummaryOffset(opcode, summary_start + length, len(group)))
            parts.append(group)
            length += len(group)
        offset_start = summary_start + length
        parts.extend(_record_bytes(o) for o in offsets)
        summary = b"".join(parts)
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
            _FOOTER_CRC_HEAD.pack(Opcode.FOOTER, 8 + 8 + 4, summary_start, offset_start), crc
        )
        stream.write(summary)
        footer = Footer(
            summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc
        )
        stream.write(_record_bytes(footer))
        stream.write(MCAP0_MAGIC)

    def _statistics(self) -> Statistics:
        return Statistics(
            attachment_count=len(self._attachment_indexes),
            channel_count=len(self._channels),
            channel_message_counts=self._message_counts,
            chunk_count=len(self._chunk_indexes),
            message_count=self._message_count,
            message_end_time=self._end_time,
            message_start_time=self._start_time,
            metadata_count=len(self._metadata_indexes),
            schema_count=len(self._schemas),
        )
