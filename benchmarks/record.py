"""Benchmark of the MCAP recording layer: write throughput and read-back speed.

Per tick the recorder writes what the run loop writes every tick: one ``edlc.SwarmState`` (node,
target, carrying, teacher, reward, activity over all robots) and one ``foxglove.PointCloud`` of
the robot positions; it flushes every 250 ticks (one episode). Reported at 50 and 1000 robots per
tick: ticks/s, MB/s of file written, microseconds per tick (state + poses, and each alone), file
size (zstd chunks); then read-back: ``read_run`` + ``Run.frame("/swarm/state")`` in rows/s.

Then the cost of recording a whole run (issue 16): ``paper-static`` with the compiled engine,
unrecorded and recorded (best of the repeats), as the overhead in percent and in microseconds per
tick (40 episodes; 12 with ``--quick``).

Usage: ``.venv/bin/python benchmarks/record.py [--quick]``; the last line is JSON.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader

from edlc.record import Recorder, read_run

EPISODE = 250


def _arrays(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    return {
        "node": rng.integers(0, 200, n).astype(np.int32),
        "target": rng.integers(0, 200, n).astype(np.int32),
        "carrying": rng.random(n) < 0.3,
        "teacher": rng.integers(-1, 2, n).astype(np.int32),
        "reward": rng.normal(size=n),
        "activity": rng.integers(0, 4, n).astype(np.int32),
    }


def _write(path: Path, robots: int, ticks: int, what: str) -> float:
    rng = np.random.default_rng(0)  # fresh data every tick (realistic compression), made up front
    frames = [_arrays(rng, robots) for _ in range(ticks)]
    xy = [
        (rng.integers(0, 500, robots).astype(float), rng.integers(0, 500, robots).astype(float))
        for _ in range(ticks)
    ]
    with Recorder(path, dt_ns=100_000_000, config={"robots": robots}, seed=0) as rec:
        t0 = time.perf_counter()
        for t in range(ticks):
            if what in ("both", "state"):
                rec.swarm_state(t, episode=t // EPISODE, **frames[t])
            if what in ("both", "poses"):
                rec.poses(t, *xy[t])
            if t % EPISODE == EPISODE - 1:
                rec.flush()
        elapsed = time.perf_counter() - t0
    return elapsed


def _best(fn: Any, repeats: int) -> float:
    return min(fn() for _ in range(repeats))


def bench(robots: int, ticks: int, repeats: int, workdir: Path) -> dict[str, Any]:
    path = workdir / f"bench-{robots}.mcap"
    both = _best(lambda: _write(path, robots, ticks, "both"), repeats)
    size = path.stat().st_size
    with open(path, "rb") as f:  # bytes of the records before compression
        raw = sum(c.uncompressed_size for c in make_reader(f).get_summary().chunk_indexes)
    state = _best(lambda: _write(workdir / "s.mcap", robots, ticks, "state"), repeats)
    poses = _best(lambda: _write(workdir / "p.mcap", robots, ticks, "poses"), repeats)

    def read() -> float:
        t0 = time.perf_counter()
        frame = read_run(path, topics=["/swarm/state"]).frame("/swarm/state")
        elapsed = time.perf_counter() - t0
        assert len(frame) == robots * ticks
        return elapsed

    read_s = _best(read, repeats)
    return {
        "robots": robots,
        "ticks": ticks,
        "write_ticks_per_s": round(ticks / both),
        "write_MB_per_s": round(size / both / 1e6, 2),
        "write_uncompressed_MB_per_s": round(raw / both / 1e6, 2),
        "us_per_tick_state_and_poses": round(both / ticks * 1e6, 2),
        "us_per_tick_state_only": round(state / ticks * 1e6, 2),
        "us_per_tick_poses_only": round(poses / ticks * 1e6, 2),
        "file_MB": round(size / 1e6, 3),
        "bytes_per_robot_tick": round(size / (robots * ticks), 2),
        "read_rows_per_s": round(robots * ticks / read_s),
        "read_s": round(read_s, 3),
    }


def run_overhead(episodes: int, repeats: int, workdir: Path) -> dict[str, Any]:
    """Wall time of ``paper-static`` unrecorded and recorded (best of ``repeats`` each)."""
    from edlc.experiment import RunConfig, run
    from edlc.sim.scenario import load_scenario

    run(RunConfig(scenario=load_scenario("small", {"episodes": 1})), None)  # compile first
    config = RunConfig(scenario=load_scenario("paper-static", {"episodes": episodes}))
    plain, recorded = [], []
    for _ in range(repeats):
        plain.append(run(config, None).wall_seconds)
        recorded.append(run(config, workdir / "run.mcap").wall_seconds)
    ticks = episodes * config.scenario.ticks
    best_plain, best_recorded = min(plain), min(recorded)
    return {
        "episodes": episodes,
        "unrecorded_s": round(best_plain, 3),
        "recorded_s": round(best_recorded, 3),
        "overhead_percent": round(100 * (best_recorded / best_plain - 1), 1),
        "recording_us_per_tick": round((best_recorded - best_plain) / ticks * 1e6, 1),
    }


def main() -> None:
    quick = "--quick" in sys.argv
    repeats = 1 if quick else 3
    cases = [(50, 2_000 if quick else 10_000), (1000, 250 if quick else 1_000)]
    results = []
    with tempfile.TemporaryDirectory() as d:
        for robots, ticks in cases:
            r = bench(robots, ticks, repeats, Path(d))
            results.append(r)
            print(
                f"{robots:5d} robots x {ticks} ticks: write {r['write_ticks_per_s']} ticks/s, "
                f"{r['write_MB_per_s']} MB/s file "
                f"({r['write_uncompressed_MB_per_s']} uncompressed), "
                f"{r['us_per_tick_state_and_poses']} us/tick "
                f"(state {r['us_per_tick_state_only']}, poses {r['us_per_tick_poses_only']}); "
                f"read {r['read_rows_per_s']} rows/s; {r['bytes_per_robot_tick']} B/robot-tick"
            )
        overhead = run_overhead(12 if quick else 40, repeats, Path(d))
    print(
        f"paper-static x {overhead['episodes']} episodes: unrecorded {overhead['unrecorded_s']} s, "
        f"recorded {overhead['recorded_s']} s: +{overhead['overhead_percent']}% "
        f"({overhead['recording_us_per_tick']} us per tick)"
    )
    print(
        json.dumps({"benchmark": "record", "repeats": repeats, "results": results, "run": overhead})
    )


if __name__ == "__main__":
    main()
