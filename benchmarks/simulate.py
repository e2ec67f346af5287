"""Benchmark of whole runs (``edlc.experiment.run``): wall time and robot-ticks per second.

Cases (the DP teacher, the bundled rescue XBT, engine ``auto``):

* ``paper-static``: 200 nodes, 50 robots, 100 episodes x 250 ticks, unrecorded and recorded
  (MCAP to a temporary file; its size is reported).
* ``large``: 2000 nodes, 1000 robots, 10 episodes, unrecorded and recorded, with the default
  graph density (``graph.p_add`` 0.1: ~400k edges) and with ``graph.p_add = 0.01`` (~42k edges).

``wall_seconds`` is what :func:`~edlc.experiment.run` reports (the episodes, without building the
world); ``setup_seconds`` is the rest (graph generation, teacher maps, first plans).

Usage: ``.venv/bin/python benchmarks/simulate.py [--quick] [--profile EPISODES]``. ``--quick`` runs
10 paper-static episodes and 2 large ones; ``--profile N`` instead profiles (cProfile) the
unrecorded paper-static run for N episodes and prints the top functions by own time and by
cumulative time. The last line is JSON.
"""

from __future__ import annotations

import cProfile
import io
import json
import pstats
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from edlc.experiment import RunConfig, run
from edlc.sim.scenario import load_scenario


def _case(name: str, preset: str, overrides: dict[str, Any], recorded: bool) -> dict[str, Any]:
    sc = load_scenario(preset, overrides)
    config = RunConfig(scenario=sc)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.mcap" if recorded else None
        started = time.perf_counter()
        result = run(config, out)
        total = time.perf_counter() - started
        size = out.stat().st_size if out is not None else 0
    ticks = result.ticks
    row = {
        "case": name,
        "recorded": recorded,
        "nodes": sc.nodes,
        "robots": sc.robots,
        "episodes": sc.episodes,
        "ticks": ticks,
        "robot_ticks": result.robot_ticks,
        "wall_seconds": round(result.wall_seconds, 3),
        "setup_seconds": round(total - result.wall_seconds, 3),
        "robot_ticks_per_s": round(result.robot_ticks / result.wall_seconds),
        "us_per_tick": round(result.wall_seconds / ticks * 1e6, 1),
        "mcap_mb": round(size / 1e6, 2),
        "first_reward": round(result.episodes[0].reward["dp"]),
        "last_reward": round(result.episodes[-1].reward["dp"]),
    }
    if "graph.p_add" in overrides:
        row["p_add"] = overrides["graph.p_add"]
    return row


def _profile(episodes: int, top: int = 25) -> dict[str, Any]:
    sc = load_scenario("paper-static", {"episodes": episodes})
    config = RunConfig(scenario=sc)
    profiler = cProfile.Profile()
    profiler.enable()
    result = run(config, None)
    profiler.disable()
    for key in ("tottime", "cumulative"):
        text = io.StringIO()
        pstats.Stats(profiler, stream=text).sort_stats(key).print_stats(top)
        print(text.getvalue())
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
    rows = sorted(
        (
            (f"{Path(f).name}:{line}({fn})", cc, tt, ct)
            for (f, line, fn), (cc, _, tt, ct, _) in stats.items()
        ),
        key=lambda r: -r[2],
    )[:top]
    return {
        "profile_episodes": episodes,
        "ticks": result.ticks,
        "profiled_wall_seconds": round(result.wall_seconds, 3),
        "top_tottime": [
            {"function": f, "calls": cc, "tottime": round(tt, 3), "cumtime": round(ct, 3)}
            for f, cc, tt, ct in rows
        ],
    }


def main(argv: list[str]) -> None:
    if "--profile" in argv:
        episodes = int(argv[argv.index("--profile") + 1])
        print(json.dumps(_profile(episodes)))
        return
    quick = "--quick" in argv
    static = {"episodes": 10 if quick else 100}
    large = {"nodes": 2000, "robots": 1000, "episodes": 2 if quick else 10}
    cases = [
        ("paper-static", "paper-static", static, False),
        ("paper-static", "paper-static", static, True),
        ("large", "paper-static", {**large, "graph.p_add": 0.01}, False),
        ("large", "paper-static", {**large, "graph.p_add": 0.01}, True),
        ("large-dense", "paper-static", large, False),
        ("large-dense", "paper-static", large, True),
    ]
    rows = []
    for name, preset, overrides, recorded in cases:
        row = _case(name, preset, overrides, recorded)
        rows.append(row)
        print(
            f"{name:>13} {'recorded' if recorded else 'unrecorded':>10}: {row['robots']:>5} robots "
            f"x {row['ticks']:>6} ticks in {row['wall_seconds']:8.2f} s "
            f"(+{row['setup_seconds']:.2f} s setup) = {row['robot_ticks_per_s']:>10,} robot-ticks/s"
            f", {row['us_per_tick']:>9,.1f} us/tick, mcap {row['mcap_mb']} MB; reward "
            f"{row['first_reward']:,} -> {row['last_reward']:,}",
            flush=True,
        )
    print(json.dumps({"benchmark": "simulate", "quick": quick, "cases": rows}))


if __name__ == "__main__":
    main(sys.argv[1:])
