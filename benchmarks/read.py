"""Benchmark of reading recordings back: MCAP to Arrow, compiled (whole topics) or one by one.

A recording like the run loop's (per tick one ``edlc.SwarmState`` and one ``foxglove.PointCloud``
of the robot positions, flushed every 250 ticks, zstd chunks) is written at 50 and at 1000 robots.
Then it is read into Arrow tables three ways, best of the repeats each:

* ``compiled``: ``read_run`` (chunks walked and payloads decoded a whole topic at a time by
  ``edlc.record._bulk``), every per-tick topic's frame, ``pyarrow.Table.from_pandas``: what
  ``edlc export`` does;
* ``message_by_message``: the path before issue 29, kept as the fallback for unusual or damaged
  data: mcap's per-record chunk reading, protobuf's ``FromString`` per message, columns by
  ``np.concatenate``, then the same Arrow conversion;
* ``read_run_state``: ``read_run(...).frame("/swarm/state")`` alone (the figure of
  ``benchmarks/record.py``), compiled;
* ``zstd_ceiling``: only reading the chunks, decompressing them and checking their CRCs (what
  any reader of the file must do; the compiled path's ceiling on one core).

A row is one robot's entry of a per-robot topic (state and poses: ``2 x robots x ticks``
rows for the first two; ``robots x ticks`` for the third). The compiled kernels are compiled (or
loaded from numba's cache) before timing.

Usage: ``.venv/bin/python benchmarks/read.py [--quick]``; the last line is JSON.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk

from edlc.record import Recorder, read_run
from edlc.record.decode import decode_tables
from edlc.record.scan import scan

EPISODE = 250
TOPICS = ("/swarm/state", "/swarm/poses")


def write(path: Path, robots: int, ticks: int) -> None:
    rng = np.random.default_rng(0)
    with Recorder(path, dt_ns=100_000_000, config={"robots": robots}, seed=0) as rec:
        for t in range(ticks):
            rec.swarm_state(
                t,
                episode=t // EPISODE,
                node=rng.integers(0, 200, robots).astype(np.int32),
                target=rng.integers(0, 200, robots).astype(np.int32),
                carrying=rng.random(robots) < 0.3,
                teacher=rng.integers(-1, 2, robots).astype(np.int32),
                reward=rng.normal(size=robots),
                activity=rng.integers(0, 4, robots).astype(np.int32),
            )
            rec.poses(t, rng.integers(0, 500, robots) * 1.0, rng.integers(0, 500, robots) * 1.0)
            if t % EPISODE == EPISODE - 1:
                rec.flush()


def compiled(path: Path) -> int:
    run = read_run(path, topics=TOPICS)
    tables = [pa.Table.from_pandas(run.frame(t), preserve_index=False) for t in TOPICS]
    return sum(len(t) for t in tables)


def message_by_message(path: Path) -> int:
    raw = scan(path, set(TOPICS))  # mcap's records, one Python object each
    rows = 0
    for topic in TOPICS:
        channel = next(c for c in raw.channels.values() if c.topic == topic)
        messages = [m for m in raw.messages if m.channel_id == channel.id]
        tables, _ = decode_tables(  # a list: parsed one by one with protobuf
            raw.schemas[channel.schema_id], channel.message_encoding, messages, raw.dt_ns, topic
        )
        rows += len(pa.Table.from_pandas(tables["default"], preserve_index=False))
    return rows


def zstd_ceiling(path: Path) -> int:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        for index in summary.chunk_indexes:
            f.seek(index.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
            assert zlib.crc32(data) == chunk.uncompressed_crc
        statistics = summary.statistics
        assert statistics is not None
    return _per_robot_rows(path)


_ROWS: dict[Path, int] = {}


def _per_robot_rows(path: Path) -> int:
    return _ROWS[path]


def state_only(path: Path) -> int:
    return len(read_run(path, topics=["/swarm/state"]).frame("/swarm/state"))


def best(fn: Callable[[Path], int], path: Path, repeats: int) -> tuple[float, int]:
    times, rows = [], 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        rows = fn(path)
        times.append(time.perf_counter() - t0)
    return min(times), rows


def bench(robots: int, ticks: int, repeats: int, folder: Path) -> dict[str, Any]:
    path = folder / f"read-{robots}.mcap"
    write(path, robots, ticks)
    _ROWS[path] = compiled(path)  # compile (or load) the kernels
    out: dict[str, Any] = {"robots": robots, "ticks": ticks, "file_MB": path.stat().st_size / 1e6}
    for name, fn in (
        ("compiled", compiled),
        ("message_by_message", message_by_message),
        ("read_run_state", state_only),
        ("zstd_ceiling", zstd_ceiling),
    ):
        seconds, rows = best(fn, path, repeats)
        out[f"{name}_rows"] = rows
        out[f"{name}_s"] = round(seconds, 4)
        out[f"{name}_rows_per_s"] = round(rows / seconds)
    out["file_MB"] = round(out["file_MB"], 2)
    out["speedup"] = round(out["compiled_rows_per_s"] / out["message_by_message_rows_per_s"], 2)
    return out


def main() -> None:
    quick = "--quick" in sys.argv
    repeats = 2 if quick else 5
    cases = [(50, 2_000 if quick else 8_000), (1000, 200 if quick else 800)]
    results = []
    with tempfile.TemporaryDirectory() as d:
        for robots, ticks in cases:
            r = bench(robots, ticks, repeats, Path(d))
            results.append(r)
            print(
                f"{robots:5d} robots x {ticks} ticks ({r['file_MB']} MB): MCAP -> Arrow "
                f"{r['compiled_rows_per_s'] / 1e6:.2f}M rows/s compiled, "
                f"{r['message_by_message_rows_per_s'] / 1e6:.2f}M message by message "
                f"(x{r['speedup']}); read_run state alone "
                f"{r['read_run_state_rows_per_s'] / 1e6:.2f}M; decompression alone "
                f"{r['zstd_ceiling_rows_per_s'] / 1e6:.2f}M"
            )
    print(json.dumps({"benchmark": "read", "repeats": repeats, "results": results}))


if __name__ == "__main__":
    main()
