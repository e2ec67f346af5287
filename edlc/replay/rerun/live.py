"""Watching a run while it runs: each episode streamed to Rerun as soon as it is on disk.

:class:`LiveView` follows the MCAP file the run writes. The recorder flushes at every episode's
end, so after each episode the bytes written since the last look are complete records; they are
parsed (schemas and channels remembered across episodes) into a :class:`~edlc.record.reader.Run`
of that episode alone and logged with the export's own :func:`~edlc.replay.rerun.log.log_run`
(its ``live`` state carries the graph in force and the styles already sent). So the viewer shows
the same entities, the same rows and the same blueprint as ``edlc replay RUN --rrd``, one episode
at a time; the MCAP file is written as usual.

Sinks: ``spawn`` (start the viewer bundled with rerun-sdk), ``connect`` (a running viewer or
server at a ``rerun+http://...`` URL) or ``save`` (an ``.rrd`` file: what the tests use).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from edlc.record.scan import RUN_METADATA, RawRecording, _dt_ns
from edlc.replay.rerun.export import RerunError, _blueprint, _stream, prepare_viewer

__all__ = ["LiveView"]


class LiveView:
    """Stream the episodes of a run being recorded to ``path`` into a Rerun sink.

    Args:
        path: The MCAP file the run writes (``edlc.experiment.run`` writes ``OUT.partial``).
        sink: ``"spawn"``, ``"connect"`` or ``"save"``.
        target: The URL for ``connect`` (default: Rerun's local viewer), the ``.rrd`` for ``save``.
        name: The run's final file (its stem makes the recording id ``edlc-<stem>``, as the
            export of that file has); default ``path``.

    Raises:
        RerunError: The sink cannot be opened (no display for ``spawn``, a bad URL or file).
    """

    def __init__(
        self,
        path: Path,
        sink: str = "spawn",
        target: str | None = None,
        name: Path | None = None,
    ) -> None:

        from edlc.replay.rerun.log import LiveState, _Logger

        self.path = Path(path)
        self.name = Path(name or path)
        self.rec = _stream(self.name, "edlc", None)
        blueprint = _blueprint()
        try:
            if sink == "spawn":
                prepare_viewer("use --rerun-connect URL or, after the run, "
                               "edlc replay RUN --rrd OUT.rrd")  # fmt: skip
                self.rec.spawn(default_blueprint=blueprint)
            elif sink == "connect":
                if target:
                    self.rec.connect_grpc(target, default_blueprint=blueprint)
                else:
                    self.rec.connect_grpc(default_blueprint=blueprint)
            elif sink == "save":
                self.rec.save(str(target), default_blueprint=blueprint)
            else:
                raise RerunError(f"unknown live sink {sink!r} (spawn, connect, save)")
        except RerunError:
            raise
        except Exception as exc:
            text = " ".join(str(exc).split()) or type(exc).__name__
            raise RerunError(f"cannot open the Rerun {sink} sink: {text.split('. ')[0]}") from None
        self.rec.send_recording_name(self.name.name)
        self._offset = 0
        self._raw = RawRecording(path=self.path, size=0)
        self._state = LiveState(_Logger(self.rec, 1))
        self.episodes = 0

    def episode_done(self, _result: Any = None) -> None:
        """Log what the run wrote since the last call (call after each episode's flush)."""
        from edlc.record.reader import Run
        from edlc.replay.rerun.log import log_run

        with open(self.path, "rb") as f:
            f.seek(self._offset)
            data = f.read()
        if not data:
            return
        messages = self._parse(data)
        raw = self._raw
        piece = RawRecording(
            path=self.name,
            size=raw.size,
            complete=True,
            data_complete=True,
            schemas=raw.schemas,
            channels=raw.channels,
            messages=messages,
            metadata=raw.metadata,
            attachments=raw.attachments,
            dt_ns=raw.dt_ns,
        )
        run = Run(piece, None, None)
        self._state.log.dt_ns = run.dt_ns
        log_run(run, self.rec, carry_graph=False, live=self._state)
        self.episodes += 1

    def _parse(self, data: bytes) -> list[Any]:
        """The complete records in ``data`` (from the last offset); the offset moves past them."""
        from mcap.records import Attachment, Channel, Message, Metadata, Schema
        from mcap.stream_reader import StreamReader

        first = self._offset == 0
        stream = io.BytesIO(data)
        reader = StreamReader(stream, skip_magic=not first, record_size_limit=None)
        messages = []
        consumed = 0
        try:
            for record in reader.records:
                if isinstance(record, Message):
                    messages.append(record)
                elif isinstance(record, Schema):
                    self._raw.schemas.setdefault(record.id, record)
                elif isinstance(record, Channel):
                    self._raw.channels.setdefault(record.id, record)
                elif isinstance(record, Metadata):
                    self._raw.metadata.append(record)
                    if record.name == RUN_METADATA:
                        self._raw.dt_ns = _dt_ns([record])
                elif isinstance(record, Attachment):
                    self._raw.attachments.append(record)
                consumed = stream.tell()
        except Exception:  # the end of what was flushed: a record cut off; read it next time
            pass
        self._offset += consumed
        self._raw.size = self._offset
        return messages

    def close(self) -> dict[str, int]:
        """Flush the stream and let go of the sink; the rows logged per entity."""
        self.rec.flush(timeout_sec=60.0)
        self.rec.disconnect()
        return dict(self._state.log.rows)
