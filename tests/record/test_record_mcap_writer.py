"""edlc's ChunkedWriter writes the bytes of mcap's own Writer, whatever the calls."""

from __future__ import annotations

import io
import random
from typing import Any

import pytest
from mcap.writer import CompressionType, Writer

from edlc.record._mcap import ChunkedWriter

Call = tuple[str, tuple[Any, ...]]


def _message(rng: random.Random, channels: list[int], t: int) -> Call:
    log_time = max(0, t * 1000 - rng.choice((0, 0, 0, 1500)))  # sometimes out of order
    data = rng.randbytes(rng.choice((0, 1, 10, 200, 2000, 9000)))
    return ("add_message", (rng.choice(channels), log_time, data, log_time, rng.randint(0, 9)))


def _script(seed: int) -> list[Call]:
    """A random sequence of writer calls: schemas, channels, messages, metadata, flushes.

    ``add_attachment_later`` stands for our deferred attachment (mcap's writer: the plain call).
    """
    rng = random.Random(seed)
    calls: list[Call] = [("start", ("", f"edlc/test-{seed}"))]
    channels: list[int] = []
    t = 0
    for _ in range(rng.randint(50, 400)):
        r = rng.random()
        if r < 0.05 or not channels:
            schema = len(channels) + 1
            calls.append(("register_schema", (f"s{schema}", "protobuf", rng.randbytes(40))))
            channels.append(len(channels) + 1)
            calls.append(("register_channel", (f"/t{len(channels)}", "protobuf", schema)))
        elif r < 0.08:
            calls.append(("add_metadata", (f"m{t}", {"k": str(t), "v": "x" * rng.randint(0, 9)})))
        elif r < 0.10:
            name = rng.choice(("add_attachment", "add_attachment_later"))
            data = rng.randbytes(rng.randint(0, 3000))
            calls.append((name, (0, t * 10, f"a{t}.bin", "application/octet-stream", data)))
        elif r < 0.14:
            calls.append(("flush", ()))
        else:
            t += rng.choice((0, 0, 1, 2))
            calls.append(_message(rng, channels, t))
    calls.append(("finish", ()))
    return calls


def _play(writer: Writer | ChunkedWriter, calls: list[Call]) -> None:
    for name, args in calls:
        if name == "add_attachment_later":
            if isinstance(writer, Writer):
                name = "add_attachment"
            else:  # the data made by a function (in a thread)
                *head, data = args
                args = (*head, lambda data=data: bytes(data))
        getattr(writer, name)(*args)


def _both(calls: list[Call], **options: Any) -> tuple[bytes, bytes]:
    """(mcap's bytes, ours) for the same calls; ``background`` is ours only."""
    background = options.pop("background", True)
    theirs, ours = io.BytesIO(), io.BytesIO()
    _play(Writer(theirs, **options), calls)
    _play(ChunkedWriter(ours, background=background, **options), calls)
    return theirs.getvalue(), ours.getvalue()


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize(
    "compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE]
)
@pytest.mark.parametrize("background", [True, False])
def test_same_bytes_as_mcap_writer(
    seed: int, compression: CompressionType, background: bool
) -> None:
    chunk_size = (1024, 8192, 64 * 1024)[seed % 3]
    theirs, ours = _both(
        _script(seed), chunk_size=chunk_size, compression=compression, background=background
    )
    assert ours == theirs


def test_flush_writes_everything_so_far() -> None:
    """After flush() the stream holds every record (a crash-safe point), background or not."""
    calls = [c for c in _script(3) if c[0] != "finish"] + [("flush", ())]
    theirs, ours = _both(calls, chunk_size=1024)
    assert ours == theirs


def test_no_messages_and_schemas_only() -> None:
    start: Call = ("start", ("", "x"))
    schema: Call = ("register_schema", ("s", "protobuf", b"abc"))
    for calls in ([start, ("finish", ())], [start, schema, ("flush", ()), ("finish", ())]):
        theirs, ours = _both(calls, chunk_size=1)
        assert ours == theirs


def test_background_errors_reach_the_caller() -> None:
    writer = ChunkedWriter(io.BytesIO())
    writer.start()

    def broken() -> bytes:
        raise RuntimeError("no data")

    writer.add_attachment_later(0, 0, "a", "application/octet-stream", broken)
    with pytest.raises(RuntimeError, match="no data"):
        writer.flush()
