"""Low-level, crash-tolerant reading of the records of an MCAP file.

A complete file (footer + summary) is read with mcap's :class:`~mcap.reader.SeekingReader`, which
skips chunks by topic and time. A file without a valid summary (a killed recording, a truncated
copy) is read with mcap's :class:`~mcap.stream_reader.StreamReader` over a *strict* stream: a
record that is cut off anywhere reads as end-of-file instead of as a short record, so a truncated
file yields exactly the records that were completely written (every chunk up to the last flush)
and then stops. A chunk that repeats an earlier one byte for byte (a copied record) is read once.
Nothing here raises on a damaged file except :class:`NotMcapError` for a file that does not start
like an MCAP file.

With ``bulk=True`` (what :func:`~edlc.record.read_run` asks for), a complete file's chunks are
walked by a compiled kernel (:func:`edlc.record._bulk.chunk_messages`) and the messages come out
per channel as :class:`~edlc.record._columns.MessageBatch` arrays instead of one Python object
each. A chunk the kernel leaves alone (one holding schema or channel records, or anything not
well formed) is read by mcap as before, with the same checks and the same errors.
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import lz4.frame  # type: ignore[import-untyped]
import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.reader import SeekingReader, breakup_chunk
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
    Message,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import StreamReader

from edlc.record._columns import MessageBatch
from edlc.record.errors import NotMcapError

__all__ = ["MAGIC", "RUN_METADATA", "RawRecording", "has_footer", "scan"]

RUN_METADATA = "edlc.run"
MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LEN = 1 + 8 + 20  # opcode, length, footer body


class _StrictStream:
    """A read-only view of a file in which a short read returns b"" (= end of file to mcap)."""

    def __init__(self, f: BinaryIO, size: int) -> None:
        self._f = f
        self._size = size
        self.position = 0  # offset of the next byte to read

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            n = self._size - self.position
        if n > self._size - self.position:
            self.position = self._size
            return b""
        data = self._f.read(n)
        self.position += len(data)
        return data if len(data) == n else b""


@dataclass
class RawRecording:
    """The records read from one MCAP file (messages still encoded).

    Attributes:
        path: The file.
        size: File size in bytes.
        complete: The file has a valid footer and summary (it was closed properly).
        data_complete: The whole data section was read (a ``DataEnd`` record was reached, or the
            file is complete): no message is missing, at most the summary.
        bytes_read: Offset up to which records were read intact (streaming read).
        header: The header record, if read.
        schemas: Schema id -> schema.
        channels: Channel id -> channel.
        messages: The messages (file order), filtered by topic and time.
        metadata: Metadata records in file order.
        attachments: Attachment records in file order.
        statistics: The summary statistics (complete files only).
        error: Why a streaming read stopped early (``None`` if it did not).
        streamed: The file was read by streaming (no usable summary).
        dt_ns: Tick duration from the ``edlc.run`` record (1 when there is none).
        damaged_chunks: ``(offset, why)`` of every chunk skipped because it failed its CRC or
            did not decompress or parse (a complete file; its messages are lost, the rest read).
        stray_messages: Messages skipped because their channel is not in the summary.
        damaged_attachments: Attachments of a complete file left out: their CRC does not hold.
        duplicate_chunks: Offsets of the chunks skipped because they repeat an earlier chunk
            byte for byte (a copied record: its messages are read once).
        summary_error: Why the file's summary could not be used although it has a footer
            (``None``: it was used, or the file has none); the file was then streamed.
        batches: With ``scan(..., bulk=True)`` on a file read through its summary: the messages
            per channel id (``messages`` is then empty); ``None`` otherwise.
    """

    path: Path
    size: int
    complete: bool = False
    data_complete: bool = False
    bytes_read: int = 0
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    statistics: Statistics | None = None
    error: str | None = None
    streamed: bool = False
    dt_ns: int = 1
    damaged_chunks: list[tuple[int, str]] = field(default_factory=list)
    damaged_attachments: list[str] = field(default_factory=list)
    stray_messages: int = 0
    duplicate_chunks: list[int] = field(default_factory=list)
    summary_error: str | None = None
    batches: dict[int, MessageBatch] | None = None


def _chunk_key(chunk: Chunk) -> _Key:
    """What identifies a chunk's content: two chunks with the same key are one record copied."""
    return (
        chunk.message_start_time,
        chunk.message_end_time,
        chunk.uncompressed_size,
        chunk.uncompressed_crc,
        chunk.compression,
        len(chunk.data),
        zlib.crc32(chunk.data),
    )


def _check_magic(path: Path, f: BinaryIO, size: int) -> None:
    if size < len(MAGIC):  # empty, or cut inside the magic: nothing of a run to read
        raise NotMcapError(path, f"{size} bytes, too short for an MCAP file")
    if f.read(len(MAGIC)) != MAGIC:
        raise NotMcapError(path)


def _has_footer(f: BinaryIO, size: int) -> bool:
    if size < 2 * len(MAGIC) + _FOOTER_LEN:
        return False
    f.seek(size - len(MAGIC) - _FOOTER_LEN)
    tail = f.read(len(MAGIC) + _FOOTER_LEN)
    return (
        tail[-len(MAGIC) :] == MAGIC and tail[0] == 0x02 and struct.unpack("<Q", tail[1:9])[0] == 20
    )


def _dt_ns(metadata: list[Metadata]) -> int:
    """Tick duration from the ``edlc.run`` record (1 when absent: ticks are ns)."""
    for record in metadata:
        if record.name == RUN_METADATA:
            try:
                value = json.loads(record.metadata.get("dt_ns", "1"))
            except (ValueError, RecursionError):
                return 1  # damaged: RunInfo.from_metadata names it when the run is read
            return value if isinstance(value, int) and value >= 1 else 1
    return 1


def _bounds(dt_ns: int, start: int | None, end: int | None) -> tuple[int | None, int | None]:
    return (None if start is None else start * dt_ns, None if end is None else end * dt_ns)


def has_footer(path: str | os.PathLike[str]) -> bool:
    """Whether the file ends with an MCAP footer and magic (it was closed; cheap check)."""
    with open(path, "rb") as f:
        return _has_footer(f, os.fstat(f.fileno()).st_size)


def _seeking(
    raw: RawRecording,
    f: BinaryIO,
    topics: set[str] | None,
    start: int | None,
    end: int | None,
    bulk: bool = False,
) -> bool:
    """Read a complete file through its summary; False if the summary is absent or unusable."""
    try:
        f.seek(0)
        reader = SeekingReader(f, record_size_limit=raw.size)
        summary = reader.get_summary()
        if summary is None:
            return False
        empty = summary.statistics is not None and summary.statistics.message_count == 0
        if not summary.chunk_indexes and not empty:  # an unchunked file: stream it
            return False
        raw.header = reader.get_header()
        raw.schemas = dict(summary.schemas)
        raw.channels = dict(summary.channels)
        raw.statistics = summary.statistics
        raw.metadata = list(reader.iter_metadata())
        raw.attachments = _checked_attachments(raw, f, summary.attachment_indexes)
        raw.dt_ns = _dt_ns(raw.metadata)
        start, end = _bounds(raw.dt_ns, start, end)
        wanted = (
            None
            if topics is None
            else [c.topic for c in raw.channels.values() if c.topic in topics]
        )
        raw.batches = {} if bulk else None
        if empty or (wanted is not None and not wanted):
            raw.messages = []
        else:
            ids = (
                None
                if wanted is None
                else {c.id for c in raw.channels.values() if c.topic in wanted}
            )
            raw.messages = _chunk_messages(raw, f, summary.chunk_indexes, ids, start, end, bulk)
    except Exception as exc:  # a damaged summary: fall back to the streaming read
        raw.summary_error = f"{type(exc).__name__}: {exc}"
        return False
    raw.complete = True
    raw.data_complete = not raw.damaged_chunks
    raw.bytes_read = raw.size
    return True


def _checked_attachments(
    raw: RawRecording, f: BinaryIO, indexes: list[AttachmentIndex]
) -> list[Attachment]:
    """The attachments whose CRC holds, in file order; the others are noted as damaged."""
    out = []
    for index in sorted(indexes, key=lambda i: i.offset):
        try:
            f.seek(index.offset)
            record = f.read(index.length)
            (stored,) = struct.unpack("<I", record[-4:])
            if record[0] != 0x09 or (stored and stored != zlib.crc32(record[9:-4])):
                raise ValueError("CRC mismatch")
            f.seek(index.offset + 9)
            out.append(Attachment.read(ReadDataStream(f)))
        except Exception as exc:
            raw.damaged_attachments.append(f"{index.name} ({type(exc).__name__}: {exc})")
    return out


def _chunk_messages(
    raw: RawRecording,
    f: BinaryIO,
    indexes: list[ChunkIndex],
    channel_ids: set[int] | None,
    start: int | None,
    end: int | None,
    bulk: bool = False,
) -> list[Message]:
    """The messages of the chunks that may hold wanted ones, in file order, CRCs checked.

    A chunk that fails its CRC, does not decompress or does not parse is skipped and noted in
    ``raw.damaged_chunks``: its messages are lost, the other chunks are read. With ``bulk``
    the messages go to ``raw.batches`` (per channel) and the list returned is empty.
    """
    out: list[Message] = []
    parts: dict[int, list[MessageBatch]] = {}
    fast = _BulkChunks(raw, channel_ids, start, end) if bulk else None
    seen: set[tuple[int, int, int, int, str, int, int]] = set()
    wanted = [
        index
        for index in sorted(indexes, key=lambda i: i.chunk_start_offset)
        if not (start is not None and index.message_end_time < start)
        and not (end is not None and index.message_start_time >= end)
        and not (
            channel_ids is not None and not channel_ids.intersection(index.message_index_offsets)
        )
    ]
    for index, chunk, batches, error, known_key in _read_chunks(f, wanted, fast):
        records: list[McapRecord] = []
        if error is None and batches is None and chunk is not None:
            try:
                records = list(breakup_chunk(chunk, validate_crc=True))
            except Exception as exc:  # CRC mismatch, bad compression, cut records
                error = exc
        if error is not None or chunk is None:  # skip the chunk
            why = f"{type(error).__name__}: {error}"
            raw.damaged_chunks.append((index.chunk_start_offset, why))
            continue
        key = known_key or _chunk_key(chunk)
        if key in seen:  # a chunk index listed twice, or a chunk copied: its messages once
            raw.duplicate_chunks.append(index.chunk_start_offset)
            continue
        seen.add(key)
        if batches is not None:
            found, stray = batches
            raw.stray_messages += stray
            for channel, batch in found.items():
                parts.setdefault(channel, []).append(batch)
            continue
        mine: list[Message] = out if fast is None else []
        for record in records:
            if not isinstance(record, Message):
                continue
            if record.channel_id not in raw.channels:
                raw.stray_messages += 1
                continue
            if channel_ids is not None and record.channel_id not in channel_ids:
                continue
            if (start is None or record.log_time >= start) and (
                end is None or record.log_time < end
            ):
                mine.append(record)
        if fast is not None and mine:  # a chunk mcap read: its messages as batches too
            by_channel: dict[int, list[Message]] = {}
            for record in mine:
                by_channel.setdefault(record.channel_id, []).append(record)
            for channel, messages in by_channel.items():
                parts.setdefault(channel, []).append(MessageBatch.from_messages(channel, messages))
    if fast is not None:
        raw.batches = {c: MessageBatch.concat(c, p) for c, p in sorted(parts.items())}
    return out


_Found = tuple[dict[int, MessageBatch], int]
_Key = tuple[int, int, int, int, str, int, int]
_Work = tuple[_Found | None, _Key]
_Pending = tuple[ChunkIndex, Chunk | None, "Future[_Work] | None", Exception | None]
_Read = tuple[ChunkIndex, Chunk | None, _Found | None, Exception | None, _Key | None]
_AHEAD = 4
"""Chunks decompressed and walked ahead of the one being gathered (a bulk read)."""


def _read_chunks(
    f: BinaryIO, indexes: list[ChunkIndex], fast: _BulkChunks | None
) -> Iterator[_Read]:
    """``(index, chunk, its messages by the kernel or None, the error reading it, its key)``.

    In file order; the key (:func:`_chunk_key`) is ``None`` when not computed yet. In a bulk
    read, chunks are decompressed, CRC-checked, keyed and walked on two threads (zstd, zlib and
    the kernel release the GIL) while the file is read in order: the results, and so the
    recording read, are those of a sequential read.
    """

    def read(index: ChunkIndex) -> tuple[Chunk | None, Exception | None]:
        try:
            f.seek(index.chunk_start_offset + 1 + 8)
            return Chunk.read(ReadDataStream(f)), None
        except Exception as exc:  # a damaged record: the chunk is skipped
            return None, exc

    if fast is None or len(indexes) < 2 or (os.cpu_count() or 1) < 2:
        for index in indexes:
            chunk, error = read(index)
            found = None if fast is None or chunk is None else fast.read(chunk)
            yield index, chunk, found, error, None
        return
    bulk = fast

    def work(chunk: Chunk) -> _Work:
        return bulk.read(chunk), _chunk_key(chunk)

    def done(pending: _Pending) -> _Read:
        index, chunk, future, error = pending
        if future is None:
            return index, chunk, None, error, None
        found, key = future.result()
        return index, chunk, found, error, key

    with ThreadPoolExecutor(max_workers=2) as pool:
        window: deque[_Pending] = deque()
        for index in indexes:
            chunk, error = read(index)
            future = None if chunk is None else pool.submit(work, chunk)
            window.append((index, chunk, future, error))
            if len(window) > _AHEAD:
                yield done(window.popleft())
        while window:
            yield done(window.popleft())


_MAX_U64 = 2**64 - 1


class _BulkChunks:
    """Reads chunks with :func:`edlc.record._bulk.chunk_messages` (a compiled walk)."""

    def __init__(
        self, raw: RawRecording, ids: set[int] | None, start: int | None, end: int | None
    ) -> None:
        from edlc.record import _bulk  # numba: only for a bulk read

        self._chunk_messages = _bulk.chunk_messages
        self.known = np.zeros(1 << 16, dtype=np.bool_)
        self.known[[c for c in raw.channels if 0 <= c < 1 << 16]] = True
        self.want = self.known.copy()
        if ids is not None:
            self.want[:] = False
            self.want[[c for c in ids if 0 <= c < 1 << 16]] = True
        self.lo = min(max(start or 0, 0), _MAX_U64)
        self.hi = None if end is None or end > _MAX_U64 else max(end, 0)

    def read(self, chunk: Chunk) -> _Found | None:
        """The chunk's wanted messages and its strays; ``None``: leave it to mcap."""
        try:
            if chunk.compression == "zstd":
                data: bytes = zstandard.decompress(chunk.data, chunk.uncompressed_size)
            elif chunk.compression == "lz4":
                data = lz4.frame.decompress(chunk.data)
            elif chunk.compression == "":
                data = chunk.data
            else:
                return None
            if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
                return None
            return self._chunk_messages(data, self.want, self.known, self.lo, self.hi)
        except Exception:  # mcap reads it again and names what is wrong
            return None


def _unchunked(raw: RawRecording, records: Iterable[McapRecord]) -> Iterator[McapRecord]:
    """The records with every chunk broken up (CRC checked); a repeated chunk is skipped.

    A chunk starts at ``raw.bytes_read`` (the end of the record read before it).
    """
    seen: set[tuple[int, int, int, int, str, int, int]] = set()
    for record in records:
        if not isinstance(record, Chunk):
            yield record
            continue
        key = _chunk_key(record)
        if key in seen:
            raw.duplicate_chunks.append(raw.bytes_read)
            continue
        seen.add(key)
        yield from breakup_chunk(record, validate_crc=True)


def _streaming(
    raw: RawRecording, f: BinaryIO, topics: set[str] | None, start: int | None, end: int | None
) -> None:
    """Read record by record until the file ends or a record is damaged."""
    f.seek(0)
    strict = _StrictStream(f, raw.size)
    reader = StreamReader(
        strict,  # type: ignore[arg-type]
        emit_chunks=True,
        validate_crcs=True,
        record_size_limit=raw.size,
    )
    keep: dict[int, bool] = {}
    raw.streamed = True
    lo, hi = _bounds(raw.dt_ns, start, end)
    try:
        for record in _unchunked(raw, reader.records):
            if isinstance(record, Message):
                ok = keep.get(record.channel_id)
                if ok is None:
                    channel = raw.channels.get(record.channel_id)
                    ok = channel is not None and (topics is None or channel.topic in topics)
                    keep[record.channel_id] = ok
                if (
                    ok
                    and (lo is None or record.log_time >= lo)
                    and (hi is None or record.log_time < hi)
                ):
                    raw.messages.append(record)
            elif isinstance(record, Channel):
                raw.channels.setdefault(record.id, record)
            elif isinstance(record, Schema):
                raw.schemas.setdefault(record.id, record)
            elif isinstance(record, Metadata):
                raw.metadata.append(record)
                if record.name == RUN_METADATA:
                    raw.dt_ns = _dt_ns([record])
                    lo, hi = _bounds(raw.dt_ns, start, end)
            elif isinstance(record, Attachment):
                raw.attachments.append(record)
            elif isinstance(record, Header):
                raw.header = record
            elif isinstance(record, DataEnd):
                raw.data_complete = True
            elif isinstance(record, Statistics):
                raw.statistics = record
            elif isinstance(record, Footer):
                if strict.read(len(MAGIC)) == MAGIC and strict.position == raw.size:
                    raw.bytes_read = raw.size
                else:
                    raw.bytes_read = strict.position
                    raw.error = "the file ends inside its closing magic bytes"
                return
            raw.bytes_read = strict.position
    except EndOfFile:
        raw.error = "the file ends inside a record (it was cut off or the recording was killed)"
    except Exception as exc:  # any damage: stop here, keep what was read
        raw.error = f"damaged record after byte {raw.bytes_read}: {type(exc).__name__}: {exc}"
    if raw.bytes_read < strict.position and raw.error is None:  # pragma: no cover - defensive
        raw.error = "unreadable bytes at the end of the file"


def scan(
    path: str | os.PathLike[str],
    topics: set[str] | None = None,
    start: int | None = None,
    end: int | None = None,
    *,
    bulk: bool = False,
) -> RawRecording:
    """Read every readable record of an MCAP file.

    Args:
        path: The file.
        topics: Only messages of these topics (``None``: all).
        start: Only messages of ticks ``>= start`` (``log_time >= start * dt_ns``).
        end: Only messages of ticks ``< end``.
        bulk: Read a complete file's messages into ``batches`` per channel (compiled, see the
            module) rather than ``messages``.

    Returns:
        The records; ``complete`` tells whether the file was closed properly.

    Raises:
        NotMcapError: The file does not start with the MCAP magic bytes.
        OSError: The file cannot be opened.
    """
    p = Path(path)
    if p.exists() and not p.is_file():
        raise NotMcapError(p, "not a regular file")
    with open(p, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        _check_magic(p, f, size)
        raw = RawRecording(path=p, size=size)
        if _has_footer(f, size) and _seeking(raw, f, topics, start, end, bulk):
            return raw
        raw = RawRecording(path=p, size=size, summary_error=raw.summary_error)
        _streaming(raw, f, topics, start, end)
        if raw.bytes_read == size and raw.error is None:
            # A closed file without a (usable) summary: complete, but read by streaming.
            raw.complete = True
            raw.data_complete = True
    return raw
