"""Recovery of a damaged recording: rewrite every readable record into a complete MCAP file.

A killed run leaves a file without summary and index (and maybe a half-written last chunk).
:func:`recover` reads it with the tolerant streaming reader and writes a new file with the same
schemas, channels, metadata, attachments and messages (same times and sequence numbers), a fresh
chunk index and a summary, plus an ``edlc.recovered`` metadata record saying what was done.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.writer import Writer

from edlc.record.errors import RecordError, RecoverError
from edlc.record.output import OutputLock, atomic_path, make_folder
from edlc.record.reader import RunInfo, read_all
from edlc.record.scan import RUN_METADATA, scan

__all__ = ["RecoveryReport", "recover"]


@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover` saved.

    Attributes:
        source: The damaged file.
        output: The complete file written.
        messages: Messages written.
        ticks: Distinct ticks with at least one message.
        last_tick: The last tick saved (``None`` if no message).
        metadata: Metadata records written (without ``edlc.recovered``).
        attachments: Attachments written.
        input_complete: The source was already a complete file.
        data_complete: The whole data section of the source was read: nothing was lost.
        bytes_read: Bytes of the source read intact.
        size: Size of the source.
        error: Why reading the source stopped early, if it did.
        damaged_chunks: Chunks of a complete source skipped as damaged (CRC, compression).
    """

    source: Path
    output: Path
    messages: int
    ticks: int
    last_tick: int | None
    metadata: int
    attachments: int
    input_complete: bool
    data_complete: bool
    bytes_read: int
    size: int
    error: str | None
    damaged_chunks: int = 0

    @property
    def lost(self) -> bool:
        """Whether part of the source could not be read (the unflushed tail of a killed run)."""
        return not self.data_complete

    def describe(self) -> str:
        """A short human-readable account (the lines ``edlc recover`` prints)."""
        last = "none" if self.last_tick is None else str(self.last_tick)
        lines = [
            f"saved {self.messages} messages, {self.ticks} ticks (last tick {last}), "
            f"{self.metadata} metadata records, {self.attachments} attachments "
            f"-> {self.output}"
        ]
        if self.input_complete:
            lines.append("nothing lost: the input was already complete")
        elif self.data_complete:
            lines.append("nothing lost: only the summary was missing (rebuilt)")
        elif self.size > self.bytes_read:
            lines.append(
                f"lost: {self.size - self.bytes_read} bytes after byte {self.bytes_read}"
                " could not be read (data written after the last flush)"
            )
        else:  # killed right at a flush: every byte is there, the data section just has no end
            lines.append(
                "nothing lost that was written: the file ends at a record boundary (byte "
                f"{self.bytes_read}); messages the run had not flushed yet never reached it"
            )
        if self.damaged_chunks:
            lines.append(f"lost: {self.damaged_chunks} damaged chunk(s) of the input were skipped")
        return "\n".join(lines)


def recover(
    source: str | os.PathLike[str], output: str | os.PathLike[str], *, overwrite: bool = False
) -> RecoveryReport:
    """Rewrite every readable message of ``source`` into a complete file ``output``.

    Args:
        source: The (possibly damaged) MCAP file.
        output: Where to write the complete file (atomically: a temporary file, read back, then
            renamed over ``output``; refused while a run writes ``output``).
        overwrite: Replace ``output`` if it exists.

    Returns:
        A :class:`RecoveryReport`.

    Raises:
        NotMcapError: ``source`` is not an MCAP file.
        RecoverError: ``output`` is ``source``, or exists and ``overwrite`` is false.
        OutputError: Another run is writing ``output``, or the file system refused the write
            (``output`` is then as it was).
    """
    src, dst = Path(source), Path(output)
    if dst.exists() and (dst.resolve() == src.resolve()):
        raise RecoverError(f"output {dst} is the input; write the recovered file elsewhere")
    if dst.exists() and not overwrite:
        raise RecoverError(f"{dst} exists; pass --force (overwrite=True) to replace it")
    raw = scan(src)
    run_record = [m for m in raw.metadata if m.name == RUN_METADATA]
    if run_record:  # no CRC covers metadata: a damaged edlc.run would make the copy unreadable
        try:
            RunInfo.from_metadata(dict(run_record[-1].metadata))
        except RecordError as exc:
            raise RecoverError(f"{src}: cannot recover: {exc}; nothing written") from None
    make_folder(dst)
    with OutputLock(dst), atomic_path(dst) as tmp:  # dst is replaced only by a checked copy
        with open(tmp, "wb") as f:
            writer = Writer(f)
            header = raw.header
            if header is not None:
                writer.start(profile=header.profile, library=header.library)
            else:
                writer.start()
            schema_ids = {0: 0}
            for sid in sorted(raw.schemas):
                s = raw.schemas[sid]
                schema_ids[sid] = writer.register_schema(
                    name=s.name, encoding=s.encoding, data=s.data
                )
            channel_ids = {}
            for cid in sorted(raw.channels):
                c = raw.channels[cid]
                if c.schema_id not in schema_ids:
                    continue
                channel_ids[cid] = writer.register_channel(
                    topic=c.topic,
                    message_encoding=c.message_encoding,
                    schema_id=schema_ids[c.schema_id],
                    metadata=dict(c.metadata),
                )
            for m in raw.metadata:
                writer.add_metadata(m.name, dict(m.metadata))
            for a in raw.attachments:
                writer.add_attachment(
                    create_time=a.create_time,
                    log_time=a.log_time,
                    name=a.name,
                    media_type=a.media_type,
                    data=a.data,
                )
            written = []
            for msg in raw.messages:
                out_id = channel_ids.get(msg.channel_id)
                if out_id is None or not 0 <= msg.log_time < 2**63:  # no channel, a bad time
                    continue
                writer.add_message(out_id, msg.log_time, msg.data, msg.publish_time, msg.sequence)
                written.append(msg.log_time)
            times = np.unique(np.asarray(written, dtype=np.int64) // raw.dt_ns)
            writer.add_metadata(
                "edlc.recovered",
                {
                    "source": src.name,
                    "source_bytes": str(raw.size),
                    "bytes_read": str(raw.bytes_read),
                    "data_complete": str(raw.data_complete).lower(),
                    "messages": str(len(written)),
                },
            )
            writer.finish()
        _check_readable(tmp, src)
    return RecoveryReport(
        source=src,
        output=dst,
        messages=len(written),
        ticks=len(times),
        last_tick=int(times[-1]) if len(times) else None,
        metadata=len(raw.metadata),
        attachments=len(raw.attachments),
        input_complete=raw.complete,
        data_complete=raw.data_complete,
        bytes_read=raw.bytes_read,
        size=raw.size,
        error=raw.error,
        damaged_chunks=len(raw.damaged_chunks),
    )


def _check_readable(path: Path, source: Path) -> None:
    """Read the recovered file back, every topic decoded; never hand out a file that fails."""
    try:
        read_all(path)
    except RecordError as exc:
        raise RecoverError(
            f"{source}: cannot recover: the copy would not be readable ({exc}); nothing written"
        ) from None
