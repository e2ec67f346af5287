"""Benchmark of whole runs (``edlc.experiment.run``): wall time and robot-ticks/s, per engine.

Every case runs with the compiled engine and the batched engine, one after the other (the same
load), so their figures stand side by side:

* ``paper-static``: 200 nodes, 50 robots, 100 episodes x 250 ticks, one DP teacher, unrecorded
  and recorded (MCAP to a temporary file; its size is reported). The recording overhead is
  ``recorded / unrecorded - 1``.
* ``paper-catastrophic-3``: the catastrophic scenario with oracle, dp-red and dp-black (three
  swarms), recorded: what ``edlc simulate -s paper-catastrophic -t oracle,dp-red,dp-black`` does.
* ``1000x2000``: 1000 robots on 2000 nodes (``graph.p_add`` 0.01: about 42k edges), 10 episodes,
  unrecorded.
* ``cli``: ``edlc simulate -s small`` in a fresh process with an empty numba cache (cold:
  compiling) and again (warm: the cache), wall time of the whole command.

``wall_seconds`` is what :func:`~edlc.experiment.run` reports (the episodes, without building the
world); ``setup_seconds`` is the rest (graph generation, teacher maps, first plans).

Usage: ``.venv/bin/python benchmarks/simulate.py [--quick] [--profile EPISODES]``. ``--quick`` runs
10 paper-static episodes and 2 of the others; ``--profile N`` instead profiles (cProfile) the
recorded paper-static run with the compiled engine for N episodes and prints the top functions by
own time and by cumulative time. The last line is JSON.
"""

from __future__ import annotations

import cProfile
import io
import json
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from edlc.experiment import RunConfig, run
from edlc.sim.scenario import load_scenario


def _case(
    name: str,
    preset: str,
    overrides: dict[str, Any],
    recorded: bool,
    engine: str,
    teachers: tuple[str, ...] = ("dp",),
) -> dict[str, Any]:
    sc = load_scenario(preset, overrides)
    config = RunConfig(scenario=sc, teachers=teachers, engine=engine)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.mcap" if recorded else None
        started = time.perf_counter()
        result = run(config, out)
        total = time.perf_counter() - started
        size = out.stat().st_size if out is not None else 0
    ticks = result.ticks
    row = {
        "case": name,
        "engine": engine,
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
        "first_reward": round(result.episodes[0].reward[result.teacher_names[0]]),
        "last_reward": round(result.episodes[-1].reward[result.teacher_names[0]]),
    }
    if "graph.p_add" in overrides:
        row["p_add"] = overrides["graph.p_add"]
    return row


def _cli_times() -> dict[str, float]:
    """``edlc simulate -s small`` in a fresh process: cold (empty numba cache), then warm."""
    edlc = Path(sys.executable).with_name("edlc")
    times = {}
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold", "warm"):
            started = time.perf_counter()
            subprocess.run(
                [str(edlc), "simulate", "-s", "small", "-q", "-o", f"{out}/{label}.mcap"],
                env=env,
                check=True,
            )
            times[f"cli_small_{label}_seconds"] = round(time.perf_counter() - started, 2)
    return times


def _profile(episodes: int, top: int = 25) -> dict[str, Any]:
    sc = load_scenario("paper-static", {"episodes": episodes})
    config = RunConfig(scenario=sc, engine="compiled")
    run(RunConfig(scenario=load_scenario("small", {"episodes": 1})), None)  # compile first
    profiler = cProfile.Profile()
    with tempfile.TemporaryDirectory() as tmp:
        profiler.enable()
        result = run(config, Path(tmp) / "run.mcap")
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
    catastrophic = {"episodes": 30 if quick else 100}
    big = {"nodes": 2000, "robots": 1000, "episodes": 2 if quick else 10, "graph.p_add": 0.01}
    three = ("oracle", "dp-red", "dp-black")
    cases: list[tuple[str, str, dict[str, Any], bool, tuple[str, ...]]] = [
        ("paper-static", "paper-static", static, False, ("dp",)),
        ("paper-static", "paper-static", static, True, ("dp",)),
        ("paper-catastrophic-3", "paper-catastrophic", catastrophic, True, three),
        ("1000x2000", "paper-static", big, False, ("dp",)),
    ]
    run(RunConfig(scenario=load_scenario("small", {"episodes": 1})), None)  # compile first
    rows = []
    for name, preset, overrides, recorded, teachers in cases:
        for engine in ("compiled", "batched"):
            row = _case(name, preset, overrides, recorded, engine, teachers)
            rows.append(row)
            print(
                f"{name:>20} {engine:>8} {'recorded' if recorded else 'unrecorded':>10}: "
                f"{row['robots']:>5} robots x {row['ticks']:>6} ticks in "
                f"{row['wall_seconds']:8.2f} s (+{row['setup_seconds']:.2f} s setup) = "
                f"{row['robot_ticks_per_s']:>10,} robot-ticks/s, {row['us_per_tick']:>9,.1f} "
                f"us/tick, mcap {row['mcap_mb']} MB",
                flush=True,
            )
    summary: dict[str, Any] = {}
    for engine in ("compiled", "batched"):
        by = {(r["case"], r["recorded"]): r for r in rows if r["engine"] == engine}
        plain, recorded = by[("paper-static", False)], by[("paper-static", True)]
        summary[engine] = {
            "paper_static_recorded_robot_ticks_per_s": recorded["robot_ticks_per_s"],
            "paper_static_recorded_seconds": recorded["wall_seconds"],
            "recording_overhead": round(recorded["wall_seconds"] / plain["wall_seconds"] - 1, 3),
            "catastrophic_3_recorded_seconds": by[("paper-catastrophic-3", True)]["wall_seconds"],
            "robots_1000_nodes_2000_robot_ticks_per_s": by[("1000x2000", False)][
                "robot_ticks_per_s"
            ],
        }
    summary["speedup_paper_static_recorded"] = round(
        summary["batched"]["paper_static_recorded_seconds"]
        / summary["compiled"]["paper_static_recorded_seconds"],
        2,
    )
    summary.update(_cli_times())
    print(json.dumps({"benchmark": "simulate", "quick": quick, "summary": summary, "cases": rows}))


if __name__ == "__main__":
    main(sys.argv[1:])
