"""The :class:`Recorder`: writes one run to an MCAP file, one typed method per topic.

Every per-tick method takes numpy arrays over robots and writes **one** message per tick and
topic. Times are simulation times: ``log_time = publish_time = tick * dt_ns`` from 0, never the wall
clock, so the same calls give a byte-identical file. Schemas and channels are registered once, on
first use of a topic. ``flush()`` closes the current chunk and hands it to the OS: a process killed
afterwards leaves a file whose every message up to that flush is readable
(:func:`edlc.record.read_run` falls back to a streaming read; ``edlc recover`` rewrites it whole).
By default the recorder also flushes when a message of a new episode arrives.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import platform
from collections.abc import Callable, Mapping, Sequence
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType

from edlc.record import schemas as S
from edlc.record._mcap import ChunkedWriter
from edlc.record._topics import Entry, TopicWriters
from edlc.record._topics_learning import LearningWriters
from edlc.record.errors import InvalidRecordError, RecorderClosedError

__all__ = ["Recorder", "package_versions", "sha256_digest"]

_VERSION_PACKAGES = ("edlc", "numpy", "scipy", "pandas", "mcap", "protobuf", "pymunk", "networkx")
_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages that shape a run (for the ``edlc.run`` record)."""
    return dict(_package_versions())


@functools.cache
def _package_versions() -> dict[str, str]:
    """Read once per process: ``importlib.metadata`` parses each package's metadata (~9 ms)."""
    out = {"python": platform.python_version()}
    for name in _VERSION_PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            continue
    return out


def _json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def sha256_digest(data: bytes | str) -> str:
    """``sha256:<hex>`` digest of bytes (or of a str's UTF-8), e.g. for the design digest."""
    raw = data.encode() if isinstance(data, str) else data
    return "sha256:" + hashlib.sha256(raw).hexdigest()


def file_sha256(path: str | os.PathLike[str]) -> str:
    """The sha256 of a file's bytes, as hex (read in blocks: a large recording is not held)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class Recorder(TopicWriters, LearningWriters):
    """Context manager that records one run to an MCAP file.

    The per-topic methods are documented in the mixins
    :class:`~edlc.record._topics.TopicWriters` (``graph``, ``world_event``, ``swarm_state``,
    ``poses``, ``rewards``, ``log``, ``write``) and
    :class:`~edlc.record._topics_learning.LearningWriters` (``messages``, ``episode_summary``,
    ``teacher_model``, ``xbt_trace``).

    Args:
        path: Output file (created or overwritten; with ``exclusive``, created only if it does
            not exist), or an open binary stream.
        dt_ns: Duration of one tick in ns; a message of tick ``k`` is logged at ``k * dt_ns``.
        config: The run configuration (a JSON-serialisable dict), stored in ``edlc.run``.
        seed: The run's seed.
        teacher_versions: Teacher name -> registry version used by the run.
        design_digest: Digest of the XBT design (see :func:`sha256_digest`).
        versions: Package versions; default :func:`package_versions`.
        extra: More JSON-serialisable entries for the ``edlc.run`` record.
        flush_every_ticks: Also flush when this many ticks passed since the last flush.
        flush_on_episode: Flush before the first message of a new episode (default ``True``).
        chunk_size: MCAP chunk size in bytes (uncompressed).
        compression: ``"zstd"`` (default), ``"lz4"`` or ``"none"``.
        fsync: Also ``os.fsync`` on every flush (survives an OS crash, not only a killed process).
        exclusive: Refuse a ``path`` that exists (``FileExistsError``): open it with ``O_EXCL``.

    A write the file system refuses (a full disk, ...) raises its ``OSError`` from the call that
    wrote; leaving the ``with`` block with such an error writes nothing more (no summary: the
    disk takes no more), so the file keeps what the last good :meth:`flush` wrote.

    Example:
        One tick of the run loop (arrays over all robots)::

            with Recorder("run.mcap", dt_ns=100_000_000, config=cfg, seed=1) as rec:
                rec.swarm_state(t, episode=e, node=node, target=target, carrying=carrying,
                                teacher=teacher, reward=reward, activity=activity)
                rec.poses(t, x, y)
    """

    def __init__(
        self,
        path: str | os.PathLike[str] | BinaryIO,
        *,
        dt_ns: int,
        config: Mapping[str, Any] | None = None,
        seed: int | None = None,
        teacher_versions: Mapping[str, str] | None = None,
        design_digest: str = "",
        versions: Mapping[str, str] | None = None,
        extra: Mapping[str, Any] | None = None,
        flush_every_ticks: int | None = None,
        flush_on_episode: bool = True,
        chunk_size: int = 1024 * 1024,
        compression: str = "zstd",
        fsync: bool = False,
        exclusive: bool = False,
    ) -> None:
        if int(dt_ns) <= 0:
            raise InvalidRecordError(f"dt_ns must be a positive number of ns, got {dt_ns}")
        if compression not in _COMPRESSION:
            raise InvalidRecordError(f"compression must be one of {sorted(_COMPRESSION)}")
        if flush_every_ticks is not None and flush_every_ticks < 1:
            raise InvalidRecordError(f"flush_every_ticks must be >= 1, got {flush_every_ticks}")
        self.dt_ns = int(dt_ns)
        if isinstance(path, str | os.PathLike):
            self.path: Path | None = Path(path)
            opened = open(path, "xb") if exclusive else open(path, "wb")  # noqa: SIM115 - close()
            self._stream: BinaryIO = opened
            self._owns_stream = True
        else:
            self.path, self._stream, self._owns_stream = None, path, False
        self._writer = ChunkedWriter(
            self._stream, chunk_size=chunk_size, compression=_COMPRESSION[compression]
        )
        self._writer.start(profile="", library=f"edlc/{package_versions().get('edlc', '?')}")
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str, Any]] = {}  # topic -> (id, schema, class)
        self._sequence: dict[int, int] = {}
        self._flush_every = flush_every_ticks
        self._flush_on_episode = flush_on_episode
        self._fsync = fsync
        self._episode: int | None = None
        self._last_flush_tick = 0
        self._unflushed = False  # messages written since the last flush
        self._last_tick = -1
        self._trace_tables: dict[tuple[str, ...], bytes] = {}
        self._string_tables: dict[tuple[str, ...], tuple[Any, Any, int]] = {}
        self.closed = False
        run = {
            "format": S.FORMAT_VERSION,
            "dt_ns": self.dt_ns,
            "seed": seed,
            "config": dict(config or {}),
            "versions": dict(versions if versions is not None else package_versions()),
            "teacher_versions": dict(teacher_versions or {}),
            "design_digest": design_digest,
            **dict(extra or {}),
        }
        # Every value of edlc.run is JSON (strings too), so it reads back with its type.
        self._writer.add_metadata(S.RUN_METADATA, {k: _json(v) for k, v in run.items()})

    # ----------------------------------------------------------------- plumbing
    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if isinstance(exc, OSError):  # the file system refused a write: it takes no summary
            self.abandon()
            return
        error = None if exc is None else f"{exc_type.__name__ if exc_type else 'error'}: {exc}"
        self.close(error=error)

    def _check_open(self) -> None:
        if self.closed:
            raise RecorderClosedError("the recorder is closed; open a new Recorder to write more")

    def _channel(self, topic: str, message_class: Any) -> int:
        entry = self._channels.get(topic)
        if entry is not None and entry[2] is message_class:
            return entry[0]
        name = S.schema_name(message_class)
        if entry is not None:
            if entry[1] != name:
                raise InvalidRecordError(f"topic {topic} has schema {entry[1]}, not {name}")
            return entry[0]
        schema_id = self._schema_ids.get(name)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                name=name,
                encoding=SchemaEncoding.Protobuf,
                data=S.file_descriptor_set(message_class),
            )
            self._schema_ids[name] = schema_id
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=MessageEncoding.Protobuf, schema_id=schema_id
        )
        self._channels[topic] = (channel_id, name, message_class)
        self._sequence[channel_id] = 0
        return channel_id

    def declare_channel(self, topic: str, message_class: Any) -> None:
        """Register ``topic`` (and its schema) without writing a message on it.

        A cut (:mod:`edlc.experiment.cut`) keeps every channel of its parent, also those with no
        message in its range. A topic already registered is left as it is.
        """
        self._check_open()
        self._channel(topic, message_class)

    def _emit(
        self, topic: str, message_class: Any, tick: int, data: bytes, episode: int | None = None
    ) -> None:
        """Write one message of ``topic`` at ``tick`` (the per-message path: kept short)."""
        if self.closed:
            self._check_open()
        tick = int(tick)
        if tick < 0:
            raise InvalidRecordError(f"tick must be >= 0, got {tick}")
        if episode is not None and episode != self._episode and self._flush_on_episode:
            if self._episode is not None and self._unflushed:  # else: nothing a flush would write
                self.flush()
            self._episode = episode
        entry = self._channels.get(topic)
        if entry is not None and entry[2] is message_class:
            channel_id = entry[0]
        else:
            channel_id = self._channel(topic, message_class)
        ns = tick * self.dt_ns
        seq = self._sequence[channel_id]
        self._sequence[channel_id] = seq + 1
        self._writer.add_message(channel_id, ns, data, ns, seq)
        self._unflushed = True
        if tick > self._last_tick:
            self._last_tick = tick
        if self._flush_every is not None and tick - self._last_flush_tick >= self._flush_every:
            self.flush()

    def emit_batch(self, entries: Sequence[Entry]) -> None:
        """Write messages as the write methods would one by one: the same file, in fewer calls.

        Args:
            entries: ``(topic, message class, tick, payload, episode or None)`` each, in the
                order to write them (e.g. from :meth:`tick_batch`, :meth:`messages_batch` and
                :meth:`samples_batch`).
        """
        if self._flush_every is not None:  # (a flush may fall between any two messages)
            for entry in entries:
                self._emit(*entry)
            return
        if self.closed:
            self._check_open()
        pending: list[tuple[int, int, Any, int, int]] = []
        channels, sequence, dt = self._channels, self._sequence, self.dt_ns
        for topic, message_class, at, data, episode in entries:
            tick = int(at)
            if tick < 0:
                raise InvalidRecordError(f"tick must be >= 0, got {tick}")
            if episode is not None and episode != self._episode and self._flush_on_episode:
                if self._episode is not None and (self._unflushed or pending):
                    self._writer.add_messages(pending)
                    pending = []
                    self.flush()
                self._episode = episode
            known = channels.get(topic)
            if known is not None and known[2] is message_class:
                channel_id = known[0]
            else:  # (a new channel's record goes before its first message)
                self._writer.add_messages(pending)
                pending = []
                channel_id = self._channel(topic, message_class)
            ns = tick * dt
            seq = sequence[channel_id]
            sequence[channel_id] = seq + 1
            pending.append((channel_id, ns, data, ns, seq))
            self._unflushed = True
            if tick > self._last_tick:
                self._last_tick = tick
        self._writer.add_messages(pending)

    def flush(self) -> None:
        """Close the current chunk and write everything so far to the OS (crash-safe point)."""
        self._check_open()
        self._writer.flush()
        self._stream.flush()
        if self._fsync:
            os.fsync(self._stream.fileno())
        self._last_flush_tick = max(self._last_tick, 0)
        self._unflushed = False

    def close(self, error: str | None = None) -> None:
        """Write the summary and index (a complete file) and close it. Safe to call twice.

        Args:
            error: When the run failed: a one-line description, stored in the ``edlc.end`` record.
        """
        if self.closed:
            return
        end = {"status": "aborted" if error else "complete", "last_tick": str(self._last_tick)}
        if error:
            end["error"] = error
        try:
            self._writer.add_metadata("edlc.end", end)
            self._writer.finish()
            self._stream.flush()
        except BaseException:  # e.g. the disk filled up with the summary: let go of the file
            self.abandon()
            raise
        if self._owns_stream:
            self._stream.close()
        self.closed = True

    def abandon(self) -> None:
        """Close without writing anything more (after a refused write). Safe to call twice.

        The file keeps what reached it: everything up to the last good :meth:`flush` at least.
        """
        if self.closed:
            return
        self.closed = True
        if self._owns_stream:
            with contextlib.suppress(OSError):  # the buffer's rest cannot be written either
                self._stream.close()

    # ----------------------------------------------------------------- metadata
    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Add a metadata record (MCAP metadata is str -> str).

        String values are stored as they are, other values JSON-encoded (``sort_keys``).

        Args:
            name: Record name (``edlc.run`` is written by the constructor).
            data: Key -> value.
        """
        self._check_open()
        record = {str(k): v if isinstance(v, str) else _json(v) for k, v in data.items()}
        self._writer.add_metadata(name, record)

    def add_attachment(
        self,
        name: str,
        data: bytes | str,
        media_type: str = "application/octet-stream",
        *,
        tick: int = 0,
    ) -> None:
        """Attach a file (scenario, XBT design, teacher artifact); ``create_time`` is 0.

        Args:
            name: Attachment name, e.g. ``scenario.toml`` or ``teachers/dp.json``.
            data: Content (a str is stored as UTF-8).
            media_type: Media type, e.g. ``application/toml``.
            tick: Tick the attachment belongs to (its ``log_time`` is ``tick * dt_ns``).
        """
        self._check_open()
        raw = data.encode() if isinstance(data, str) else bytes(data)
        self._writer.add_attachment(
            create_time=0,
            log_time=int(tick) * self.dt_ns,
            name=name,
            media_type=media_type,
            data=raw,
        )

    def add_attachment_later(
        self,
        name: str,
        produce: Callable[[], bytes],
        media_type: str = "application/octet-stream",
        *,
        tick: int = 0,
    ) -> None:
        """Attach a file whose content ``produce()`` makes in a background thread.

        For content that is expensive to finish but needs nothing that changes meanwhile (the
        compression of a snapshot: zstd runs without the GIL). The file is the same as with
        :meth:`add_attachment` at this point; the record is written before the next record that
        goes to the file, at the latest by the next :meth:`flush`.

        Args:
            name: Attachment name.
            produce: Makes the content (called once, in another thread).
            media_type: Media type.
            tick: Tick the attachment belongs to.
        """
        self._check_open()
        self._writer.add_attachment_later(0, int(tick) * self.dt_ns, name, media_type, produce)
