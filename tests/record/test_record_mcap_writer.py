"""edlc's ChunkedWriter writes the bytes of mcap's own Writer, whatever the calls."""

from __future__ import annotations

import io
import random

import pytest
from mcap.writer import CompressionType, Writer

from edlc.record._mcap import ChunkedWriter


def _script(seed: int) -> list[tuple[str, tuple]]:
    """A random sequence of writer calls: schemas, channels, messages, metadata, flushes."""
    rng = random.Random(seed)
    calls: list[tuple[str, tuple]] = [("start", ("", f"edlc/test-{seed}"))]
    channels: list[int] = []
    schemas = 0
    t = 0
    for _ in range(rng.randint(50, 400)):
        r = rng.random()
        if r < 0.05 or not channels:
            schemas += 1
            calls.append(("register_schema", (f"s{schemas}", "protobuf", rng.randbytes(40))))
            channels.append(len(channels) + 1)
            calls.append(("register_channel", (f"/t{len(channels)}", "protobuf", schemas)))
        elif r < 0.08:
            calls.append(("add_metadata", (f"m{t}", {"k": str(t), "v": "x" * rng.randint(0, 9)})))
        elif r < 0.10:
            data = rng.randbytes(rng.randint(0, 3000))
            calls.append(
                ("add_attachment", (0, t * 10, f"a{t}.bin", "application/octet-stream", data))
            )
        elif r < 0.14:
            calls.append(("flush", ()))
        else:
            t += rng.choice((0, 0, 1, 2))
            log_time = max(0, t * 1000 - rng.choice((0, 0, 0, 1500)))  # sometimes out of order
            size = rng.choice((0, 1, 10, 200, 2000, 9000))
            calls.append(
                (
                    "add_message",
                    (
                        rng.choice(channels),
                        log_time,
                        rng.randbytes(size),
                        log_time,
                        rng.randint(0, 9),
                    ),
                )
            )
    calls.append(("finish", ()))
    return calls


def _play(writer: object, calls: list[tuple[str, tuple]]) -> None:
    for name, args in calls:
        getattr(writer, name)(*args)


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize(
    "compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE]
)
def test_same_bytes_as_mcap_writer(seed: int, compression: CompressionType) -> None:
    calls = _script(seed)
    chunk_size = (1024, 8192, 64 * 1024)[seed % 3]
    theirs, ours = io.BytesIO(), io.BytesIO()
    _play(Writer(theirs, chunk_size=chunk_size, compression=compression), calls)
    _play(ChunkedWriter(ours, chunk_size=chunk_size, compression=compression), calls)
    assert ours.getvalue() == theirs.getvalue()


def test_no_messages_and_schemas_only() -> None:
    for calls in (
        [("start", ("", "x")), ("finish", ())],
        [
            ("start", ("", "x")),
            ("register_schema", ("s", "protobuf", b"abc")),
            ("flush", ()),
            ("finish", ()),
        ],
    ):
        theirs, ours = io.BytesIO(), io.BytesIO()
        _play(Writer(theirs, chunk_size=1), calls)
        _play(ChunkedWriter(ours, chunk_size=1), calls)
        assert ours.getvalue() == theirs.getvalue()
