"""A chunked MCAP writer with a cheap ``add_message``: the bytes of ``mcap.writer.Writer``.

:class:`ChunkedWriter` writes exactly the file that ``mcap.writer.Writer(stream, chunk_size,
compression)`` writes with its other options at their defaults (chunks, every index, statistics,
summary offsets, repeated schemas and channels, summary CRC on, data-section CRC off): the same
records in the same order, the same chunk boundaries, message indexes, summary and CRCs (the tests
compare the two writers byte for byte). The records other than messages are mcap's own record
classes.

What differs is the cost of a message. mcap builds a ``Message`` object, writes it field by field
into the chunk and keeps its message index as a list of tuples; here one ``struct`` call packs the
record's header, the chunk is a plain ``BytesIO`` and the message index of a channel is a flat
list of ints, packed into its record only when the chunk is closed.
"""

from __future__ import annotations

import struct
import zlib
from io import BufferedWriter, BytesIO, RawIOBase
from typing import IO, Any

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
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
_INDEX_HEAD = struct.Struct("<BQHI")
"""Opcode, record length, channel id, byte length of the (log time, offset) pairs."""
_FOOTER_CRC_HEAD = struct.Struct("<BQQQ")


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


def _message_index(channel_id: int, pairs: list[int]) -> bytes:
    """A Message Index record from the flat ``[log_time, offset, log_time, offset, ...]``."""
    size = 8 * len(pairs)
    head = _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + size, channel_id, size)
    return head + struct.pack(f"<{len(pairs)}Q", *pairs)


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
    """

    def __init__(
        self,
        output: IO[Any],
        chunk_size: int = 1024 * 1024,
        compression: CompressionType = CompressionType.ZSTD,
    ) -> None:
        self._stream: IO[Any] = BufferedWriter(output) if isinstance(output, RawIOBase) else output
        self._chunk_size = chunk_size
        self._compression = compression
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
            self._close_chunk()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a Metadata record (outside chunks) and index it."""
        offset = self._stream.tell()
        record = _record_bytes(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))
        self._stream.write(record)

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        """Write an Attachment record (outside chunks) and index it."""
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

    def _maybe_close_chunk(self) -> None:
        if self._chunk.buffer.tell() > self._chunk_size:
            self._close_chunk()

    def _close_chunk(self) -> None:
        """Write the chunk and its message indexes (nothing when it holds no message)."""
        chunk = self._chunk
        if not chunk.messages:
            return
        raw = chunk.buffer.getvalue()
        compression, data = _compress(self._compression, raw)
        record = _record_bytes(
            Chunk(
                compression=compression,
                data=data,
                message_start_time=chunk.start_time,
                message_end_time=chunk.end_time,
                uncompressed_crc=zlib.crc32(raw),
                uncompressed_size=len(raw),
            )
        )
        stream = self._stream
        chunk_start = stream.tell()
        stream.write(record)
        index_start = chunk_start + len(record)
        offsets: dict[int, int] = {}
        indexes = []
        length = 0
        for channel_id, pairs in chunk.indexes.items():
            offsets[channel_id] = index_start + length
            indexes.append(_message_index(channel_id, pairs))
            length += len(indexes[-1])
        stream.write(b"".join(indexes))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=chunk.start_time,
                message_end_time=chunk.end_time,
                chunk_start_offset=chunk_start,
                chunk_length=len(record),
                message_index_offsets=offsets,
                message_index_length=length,
                compression=compression,
                compressed_size=len(data),
                uncompressed_size=len(raw),
            )
        )
        chunk.reset()

    def flush(self) -> None:
        """Close the chunk in progress (if it holds a message) and flush the stream."""
        self._close_chunk()
        self._stream.flush()

    # ------------------------------------------------------------------------------ summary
    def finish(self) -> None:
        """Close the chunk, write Data End, the summary, the footer and the closing magic.

        The stream is not closed.
        """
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
