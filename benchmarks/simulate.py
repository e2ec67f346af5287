"""Benchmark of whole runs (``edlc.experiment.run``): wall time and robot-ticks/s, per engine.

Every case runs four ways, one after the other (the same load), so their figures stand side by
side: ``compiled`` (the compiled engine, whole ticks in compiled segments where the run allows:
:mod:`edlc.experiment.segments`, the default, with ``--threads auto``: the tree in parallel
blocks of robots from 512 robots), ``compiled-serial`` (the same with ``--threads 1``),
``compiled-ticks`` (the compiled engine played tick by tick: ``Simulation.segments = False``, the
loop before the segments) and ``batched`` (the batched XBT evaluator):

* ``paper-static``: 200 nodes, 50 robots, 100 episodes x 250 ticks, one DP teacher, unrecorded
  and recorded (MCAP to a temporary file; its size is reported). The recording overhead is
  ``recorded / unrecorded - 1``.
* ``paper-catastrophic-3``: the catastrophic scenario with oracle, dp-red and dp-black (three
  swarms), recorded: what ``edlc simulate -s paper-catastrophic -t oracle,dp-red,dp-black`` does.
* ``1000x2000``: 1000 robots on 2000 nodes (``graph.p_add`` 0.01: about 42k edges), 10 episodes,
  unrecorded.
* ``large``: the ``large`` preset (10,000 robots on 10,000 nodes at 20 edges per node, 500 sites,
  one DP teacher), unrecorded and recorded, 3 episodes. ``plan_seconds`` is the time spent in the
  DP teacher's ``compute_plan`` during the episodes (one reverse Dijkstra per target, once per
  episode), ``plan_seconds_per_episode`` its mean per episode, ``plan_share_of_episodes`` its
  share of ``wall_seconds`` and ``plan_seconds_max`` the longest plan (episode 1 reuses the first
  plan, made in the setup, when no samples came in: its plan takes no time).
* ``rescue-q``: paper-static with the RL(Q) design (``students.controller = "q"``), 20 episodes,
  unrecorded (it plays tick by tick: its Q-tables are not in the segments).
* ``python_calls``: Python function calls per tick of paper-static on the compiled engine,
  unrecorded and recorded (``sys.setprofile``; the goal is none on the common path).
* ``huge`` (only with ``--huge``, instead of the rest): ``-s huge``, one episode, unrecorded and
  recorded, each in a fresh process: robot-ticks/s, the MCAP's size (and per million
  robot-ticks, as every case reports it) and the process's peak resident memory.
* ``original``: with ``--original`` and luajit present, the paper's original code on the same
  scenario (``../shared/original/run-original.sh default``, 100 x 250 ticks, 50 robots, about 5
  minutes), else the reference figure measured on this kind of machine
  (:data:`ORIGINAL_SECONDS`); ``speedup_vs_original_*`` divide it by edlc's paper-static time.
* ``cli``: ``edlc simulate -s small`` in a fresh process with an empty numba cache (cold:
  compiling) and again (warm: the cache), wall time of the whole command.

``wall_seconds`` is what :func:`~edlc.experiment.run` reports (the episodes, without building the
world); ``setup_seconds`` is the rest (graph generation, teacher maps, first plans).

Usage: ``.venv/bin/python benchmarks/simulate.py [--quick] [--original] [--huge]
[--profile EPISODES] [--calls]``.
``--quick`` runs 10 paper-static episodes, 2 of the others (``large`` at 25 ticks); ``--profile N``
instead profiles (cProfile) the recorded paper-static run with the compiled engine for N episodes
and prints the top functions by own time and by cumulative time; ``--calls`` only counts the Python
calls per tick. The last line is JSON.
"""

from __future__ import annotations

import contextlib
import cProfile
import io
import json
import os
import pstats
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numba

import edlc.teachers.dp
from edlc.experiment import RunConfig, run
from edlc.experiment.loop import Simulation
from edlc.experiment.threads import parallel_tree, set_threads
from edlc.sim.scenario import load_scenario

ORIGINAL_SECONDS = 313.0
"""The original LuaJIT code on paper-static (``run-original.sh default``), measured on this kind
of machine (2026-12, ``docs/original-experiment.md``): the reference when luajit is absent."""
ENGINES = ("compiled", "compiled-serial", "compiled-ticks", "batched")
ORIGINAL = Path(__file__).resolve().parents[2] / "shared" / "original" / "run-original.sh"


@contextlib.contextmanager
def _timed_plans() -> Iterator[list[float]]:
    """Collect the seconds of every ``compute_plan`` call of the DP teachers meanwhile."""
    original = edlc.teachers.dp.compute_plan
    seconds: list[float] = []

    def timed(*args: Any, **kwargs: Any) -> Any:
        started = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            seconds.append(time.perf_counter() - started)

    edlc.teachers.dp.compute_plan = timed
    try:
        yield seconds
    finally:
        edlc.teachers.dp.compute_plan = original


def _case(
    name: str,
    preset: str,
    overrides: dict[str, Any],
    recorded: bool,
    engine: str,
    teachers: tuple[str, ...] = ("dp",),
) -> dict[str, Any]:
    sc = load_scenario(preset, overrides)
    config = RunConfig(
        scenario=sc, teachers=teachers, engine="compiled" if engine != "batched" else engine
    )
    Simulation.segments = engine in ("compiled", "compiled-serial")
    set_threads(1 if engine == "compiled-serial" else None)
    with tempfile.TemporaryDirectory() as tmp, _timed_plans() as plans:
        out = Path(tmp) / "run.mcap" if recorded else None
        started = time.perf_counter()
        try:
            result = run(config, out)
        finally:
            Simulation.segments = True
            set_threads(None)
        total = time.perf_counter() - started
        size = out.stat().st_size if out is not None else 0
    ticks = result.ticks
    in_episodes = plans[1:]  # the first plan is made while building the teachers (setup)
    row = {
        "case": name,
        "engine": engine,
        "recorded": recorded,
        "nodes": sc.nodes,
        "robots": sc.robots,
        "episodes": sc.episodes,
        "ticks": ticks,
        "robot_ticks": result.robot_ticks,
        "parallel_tree": engine == "compiled" and parallel_tree(sc.robots),
        "threads": numba.get_num_threads(),
        "wall_seconds": round(result.wall_seconds, 3),
        "setup_seconds": round(total - result.wall_seconds, 3),
        "robot_ticks_per_s": round(result.robot_ticks / result.wall_seconds),
        "us_per_tick": round(result.wall_seconds / ticks * 1e6, 1),
        "mcap_mb": round(size / 1e6, 2),
        "mcap_mb_per_million_robot_ticks": round(size / result.robot_ticks, 2),
        "first_reward": round(result.episodes[0].reward[result.teacher_names[0]]),
        "last_reward": round(result.episodes[-1].reward[result.teacher_names[0]]),
    }
    if "graph.p_add" in overrides:
        row["p_add"] = overrides["graph.p_add"]
    if sc.graph.degree is not None:
        row["degree"] = sc.graph.degree
        row["plans"] = len(in_episodes)
        row["plan_seconds"] = round(sum(in_episodes), 3)
        row["plan_seconds_per_episode"] = round(sum(in_episodes) / sc.episodes, 3)
        row["plan_seconds_max"] = round(max(in_episodes, default=0.0), 3)
        row["plan_share_of_episodes"] = round(sum(in_episodes) / result.wall_seconds, 3)
    return row


_HUGE = """
import json, resource, sys, tempfile, time
from pathlib import Path
from edlc.experiment import RunConfig, run
from edlc.sim.scenario import load_scenario
recorded = sys.argv[1] == "recorded"
config = RunConfig(scenario=load_scenario("huge", {"episodes": 1}))
with tempfile.TemporaryDirectory() as tmp:
    out = Path(tmp) / "huge.mcap" if recorded else None
    started = time.perf_counter()
    result = run(config, out)
    total = time.perf_counter() - started
    size = out.stat().st_size if out else 0
print(json.dumps({
    "case": "huge", "recorded": recorded, "robots": 100_000, "ticks": result.ticks,
    "wall_seconds": round(result.wall_seconds, 2),
    "setup_seconds": round(total - result.wall_seconds, 2),
    "robot_ticks_per_s": round(result.robot_ticks / result.wall_seconds),
    "mcap_mb": round(size / 1e6, 1),
    "mcap_mb_per_million_robot_ticks": round(size / result.robot_ticks, 2),
    "peak_rss_gb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2),
}))
"""


def _huge() -> list[dict[str, Any]]:
    """``-s huge``, 1 episode, unrecorded and recorded, each in a fresh process (its peak RSS)."""
    rows = []
    for label in ("unrecorded", "recorded"):
        done = subprocess.run(
            [sys.executable, "-c", _HUGE, label], check=True, capture_output=True, text=True
        )
        rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
        print(rows[-1], flush=True)
    return rows


def _original(measure: bool) -> dict[str, Any]:
    """The original code's seconds on paper-static: measured (``--original``) or the reference."""
    if measure and shutil.which("luajit") and ORIGINAL.exists():
        with tempfile.TemporaryDirectory() as tmp:
            started = time.perf_counter()
            subprocess.run(
                [str(ORIGINAL), "default"], env={**os.environ, "OUT": f"{tmp}/out.txt"},
                check=True, stdout=subprocess.DEVNULL,
            )  # fmt: skip
            seconds = time.perf_counter() - started
        return {"original_seconds": round(seconds, 1), "original_source": "measured now"}
    why = "not asked (--original)" if not measure else "luajit or the original absent"
    return {
        "original_seconds": ORIGINAL_SECONDS,
        "original_source": f"reference figure ({why})",
    }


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


def python_calls_per_tick(episodes: int = 2, recorded: bool = False) -> dict[str, Any]:
    """Python function calls per tick of paper-static on the compiled engine (``sys.setprofile``).

    What the goal "no Python per tick" measures: calls of functions written in Python (edlc's,
    numpy's Python layer, the standard library's) per tick, and the files with the most; calls
    into C (numpy's and the kernels') are counted apart.
    """
    sc = load_scenario("paper-static", {"episodes": episodes})
    config = RunConfig(scenario=sc, engine="compiled")
    run(config, None)  # compiled and warm
    calls: Counter[str] = Counter()
    c_calls = 0

    def count(frame: Any, event: str, arg: Any) -> None:
        nonlocal c_calls
        if event == "call":
            calls[frame.f_code.co_filename.rpartition("/site-packages/")[2]] += 1
        elif event == "c_call":
            c_calls += 1

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.mcap" if recorded else None
        sys.setprofile(count)
        try:
            result = run(config, out)
        finally:
            sys.setprofile(None)
    ticks = result.ticks
    return {
        "recorded": recorded,
        "python_calls_per_tick": round(sum(calls.values()) / ticks, 1),
        "c_calls_per_tick": round(c_calls / ticks, 1),
        "top_files": {
            f.rpartition("/edlc/")[2] or f: round(n / ticks, 1) for f, n in calls.most_common(8)
        },
    }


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
    if "--huge" in argv:
        print(json.dumps({"benchmark": "simulate", "huge": _huge()}))
        return
    if "--original-only" in argv:
        print(json.dumps(_original(True)))
        return
    if "--calls" in argv:
        print(json.dumps([python_calls_per_tick(recorded=r) for r in (False, True)]))
        return
    if "--profile" in argv:
        episodes = int(argv[argv.index("--profile") + 1])
        print(json.dumps(_profile(episodes)))
        return
    quick = "--quick" in argv
    static = {"episodes": 10 if quick else 100}
    catastrophic = {"episodes": 30 if quick else 100}
    big = {"nodes": 2000, "robots": 1000, "episodes": 2 if quick else 10, "graph.p_add": 0.01}
    large: dict[str, Any] = {"episodes": 2, "ticks": 25} if quick else {"episodes": 3}
    three = ("oracle", "dp-red", "dp-black")
    rl = {"episodes": 5 if quick else 20, "students.controller": "q"}
    cases: list[tuple[str, str, dict[str, Any], bool, tuple[str, ...]]] = [
        ("paper-static", "paper-static", static, False, ("dp",)),
        ("paper-static", "paper-static", static, True, ("dp",)),
        ("paper-catastrophic-3", "paper-catastrophic", catastrophic, True, three),
        ("1000x2000", "paper-static", big, False, ("dp",)),
        ("large", "large", large, False, ("dp",)),
        ("large", "large", large, True, ("dp",)),
        ("rescue-q", "paper-static", rl, False, ("dp",)),
    ]
    for engine in ENGINES:  # compile first (each way)
        _case("warm-up", "small", {"episodes": 1}, True, engine)
    rows = []
    for name, preset, overrides, recorded, teachers in cases:
        # every kernel the case uses compiled (e.g. the planner of per-node graphs, RL(Q); two
        # episodes, so that the teachers fold samples and plan again); a damage schedule needs
        # its episodes, so damage is left out of the warm-up
        _case("warm-up", preset, {**overrides, "episodes": 2, "ticks": 5, "damage": []},
              recorded, "compiled", teachers)  # fmt: skip
        for engine in ENGINES:
            if engine == "batched" and name == "large" and recorded:
                continue  # (minutes; the batched engine's figure at this size is unrecorded)
            row = _case(name, preset, overrides, recorded, engine, teachers)
            rows.append(row)
            print(
                f"{name:>20} {engine:>14} {'recorded' if recorded else 'unrecorded':>10}: "
                f"{row['robots']:>5} robots x {row['ticks']:>6} ticks in "
                f"{row['wall_seconds']:8.2f} s (+{row['setup_seconds']:.2f} s setup) = "
                f"{row['robot_ticks_per_s']:>10,} robot-ticks/s, {row['us_per_tick']:>9,.1f} "
                f"us/tick, mcap {row['mcap_mb']} MB"
                + (f", plans {row['plan_seconds']:.2f} s" if "plan_seconds" in row else ""),
                flush=True,
            )
    summary: dict[str, Any] = {}
    for engine in ENGINES:
        by = {(r["case"], r["recorded"]): r for r in rows if r["engine"] == engine}
        plain, recorded = by[("paper-static", False)], by[("paper-static", True)]
        summary[engine] = {
            "paper_static_robot_ticks_per_s": plain["robot_ticks_per_s"],
            "paper_static_seconds": plain["wall_seconds"],
            "paper_static_recorded_robot_ticks_per_s": recorded["robot_ticks_per_s"],
            "paper_static_recorded_seconds": recorded["wall_seconds"],
            "recording_overhead": round(recorded["wall_seconds"] / plain["wall_seconds"] - 1, 3),
            "catastrophic_3_recorded_seconds": by[("paper-catastrophic-3", True)]["wall_seconds"],
            "robots_1000_nodes_2000_robot_ticks_per_s": by[("1000x2000", False)][
                "robot_ticks_per_s"
            ],
            "large_robot_ticks_per_s": by[("large", False)]["robot_ticks_per_s"],
            "large_plan_seconds_per_episode": by[("large", False)]["plan_seconds_per_episode"],
            "large_plan_share_of_episodes": by[("large", False)]["plan_share_of_episodes"],
            "large_plan_seconds_max": by[("large", False)]["plan_seconds_max"],
            "rescue_q_robot_ticks_per_s": by[("rescue-q", False)]["robot_ticks_per_s"],
        }
        if ("large", True) in by:
            summary[engine]["large_recorded_robot_ticks_per_s"] = by[("large", True)][
                "robot_ticks_per_s"
            ]
    summary["speedup_paper_static_recorded"] = round(
        summary["batched"]["paper_static_recorded_seconds"]
        / summary["compiled"]["paper_static_recorded_seconds"],
        2,
    )
    original = _original("--original" in argv)
    summary.update(original)
    scale = 1.0 if not quick else 10 / 100  # (--quick: 10 of the 100 episodes)
    for key in ("paper_static_seconds", "paper_static_recorded_seconds"):
        summary[f"speedup_vs_original_{key.removesuffix('_seconds')}"] = round(
            original["original_seconds"] * scale / summary["compiled"][key], 1
        )
    summary.update(_cli_times())
    summary["python_calls"] = [python_calls_per_tick(recorded=r) for r in (False, True)]
    print(json.dumps({"benchmark": "simulate", "quick": quick, "summary": summary, "cases": rows}))


if __name__ == "__main__":
    main(sys.argv[1:])
