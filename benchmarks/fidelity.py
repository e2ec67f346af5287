"""Fidelity benchmark: ``dp`` and ``oracle`` on the three paper scenarios, beside the original.

For each paper scenario (``paper-static``, ``paper-catastrophic``, ``paper-gradual``), each seed
and each teacher it runs edlc (unrecorded, the default engine) and prints, per run:

* ``floor_episode``: the first episode from which the teacher's epsilon stays at its floor (0.01)
  to the end of the run (``null``: never);
* ``plateau_episode``: the first episode whose reward is within 5% of the run's level (its mean
  over episodes 31-100, or over the ten episodes before a first damage after episode 20) and
  that starts a stretch of 5 episodes at 80% of it or more;
* ``recovery``: for each damage (after episode ``d``), the episodes needed to be back at 80% of
  the pre-damage level (the mean of episodes ``d-2..d``) for good: ``k`` means episodes
  ``d + k`` up to the next damage (or the end) are all at that level or above (``null``: not
  before the next damage, or no positive level to return to). An episode that is still good
  right after the damage (on its old plan) and then collapses does not count as back;
* ``mean_31_100``: the mean reward of episodes 31-100, in millions.

With ``--original K`` (and ``luajit`` with penlight installed) it also runs the paper's original
code (``../shared/original/run-original.sh``) on its scenarios ``default``, ``damage`` and ``multi``
(``perfect_info*`` for the oracle) over ``SEED=0..K-1`` and prints the same figures beside edlc's.
The original prints each episode's epsilon *before* its start-of-episode update, i.e. the value
the previous episode used; the figures here use the value each episode used.

Usage: ``.venv/bin/python benchmarks/fidelity.py [--seeds 0-7] [--quick] [--workers 2]
[--scenarios paper-static,paper-catastrophic,paper-gradual] [--teachers dp,oracle]
[--original K]``. ``--quick``: seeds 0-2 of ``paper-gradual`` and ``paper-static``, ``dp`` only.
The last line is JSON: every run's figures and a summary per scenario and teacher.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ORIGINAL = ROOT.parent / "shared" / "original" / "run-original.sh"
SCENARIOS = ("paper-static", "paper-catastrophic", "paper-gradual")
ORIGINAL_SCENARIO = {
    ("paper-static", "dp"): "default",
    ("paper-catastrophic", "dp"): "damage",
    ("paper-gradual", "dp"): "multi",
    ("paper-static", "oracle"): "perfect_info",
    ("paper-catastrophic", "oracle"): "perfect_info_damage",
    ("paper-gradual", "oracle"): "perfect_info_multi_damage",
}
DAMAGE_AFTER = {
    "paper-static": [],
    "paper-catastrophic": [25],
    "paper-gradual": list(range(10, 100, 10)),
}
"""Episodes after which each scenario damages the world (the original: on their last tick)."""
FLOOR = 0.01
PLATEAU_FROM = 31


# -- the figures ---------------------------------------------------------------------------------
def figures(rewards: list[float], epsilon: list[float], damage_after: list[int]) -> dict[str, Any]:
    """The per-run figures (see the module docstring) of one run's episode rewards and epsilons."""
    r = np.asarray(rewards, dtype=np.float64)
    n = r.size
    tail = r[PLATEAU_FROM - 1 :] if n >= PLATEAU_FROM else r
    plateau = float(tail.mean()) if tail.size else float("nan")
    floor_episode = None
    eps = np.asarray(epsilon, dtype=np.float64)
    while eps.size and not np.isfinite(eps[-1]):  # the original's last episode is not printed
        eps = eps[:-1]
    if eps.size and np.isfinite(eps).any() and eps.max() > 0:
        at_floor = eps <= FLOOR * (1 + 1e-9)
        if at_floor[-1]:
            last_off = np.flatnonzero(~at_floor)
            floor_episode = int(last_off[-1] + 2) if last_off.size else 1
    plateau_episode = None
    # The level the run settles at: episodes 31-100, or the ten episodes before a late first
    # damage (the catastrophe after episode 25 raises the later level: new shortcuts).
    first = min(damage_after, default=None)
    level = plateau if first is None or first < 20 else float(r[first - 10 : first].mean())
    if level > 0:
        for e in range(n):
            if r[e] >= 0.95 * level and np.all(r[e : e + 5] >= 0.8 * level):
                plateau_episode = e + 1
                break
    recovery: dict[str, int | None] = {}
    for j, d in enumerate(damage_after):
        if d >= n:
            continue
        level = float(r[max(0, d - 3) : d].mean())
        upto = damage_after[j + 1] if j + 1 < len(damage_after) else n  # the next damage
        upto = min(upto, n)
        k = None
        if level > 0:  # back at 80% and holding there until the next damage (or the end)
            good = r[d:upto] >= 0.8 * level
            for e in range(good.size):
                if good[e:].all():
                    k = e + 1
                    break
        recovery[str(d)] = k
    return {
        "floor_episode": floor_episode,
        "plateau_episode": plateau_episode,
        "recovery": recovery,
        "mean_31_100": round(plateau / 1e6, 3),
    }


def _summary(runs: list[dict[str, Any]], static_plateau: float | None) -> dict[str, Any]:
    """Across seeds: how many reach the floor before episode 30, and the recoveries.

    Also the worst recovery from episode 20 on, the mean of episodes 31-100 and its share of the
    static plateau.
    """
    floors = [x["floor_episode"] for x in runs]
    rec = [v for x in runs for d, v in x["recovery"].items() if int(d) >= 20]
    means = [x["mean_31_100"] for x in runs]
    out: dict[str, Any] = {
        "seeds": len(runs),
        "floor_before_30": sum(1 for f in floors if f is not None and f < 30),
        "recoveries_from_20": len(rec),
        "recoveries_within_4": sum(1 for v in rec if v is not None and v <= 4),
        "worst_recovery_from_20": None if None in rec or not rec else max(rec),
        "mean_31_100": round(float(np.mean(means)), 3) if means else None,
        "plateau_episodes": [x["plateau_episode"] for x in runs],
    }
    if static_plateau:
        out["share_of_static_plateau"] = round(float(np.mean(means)) / static_plateau, 3)
    return out


# -- edlc ----------------------------------------------------------------------------------------
def run_edlc(job: tuple[str, str, int]) -> dict[str, Any]:
    """One edlc run (unrecorded): its episode rewards and epsilons."""
    from edlc.experiment import RunConfig, run
    from edlc.sim.scenario.load import load_scenario

    scenario, teacher, seed = job
    started = time.perf_counter()
    result = run(RunConfig(load_scenario(scenario, {"seed": seed}), (teacher,)), None)
    return {
        "rewards": [e.reward[teacher] for e in result.episodes],
        "epsilon": [e.epsilon[teacher] for e in result.episodes],
        "seconds": round(time.perf_counter() - started, 1),
    }


# -- the original ----------------------------------------------------------------------------------
_EPISODE = re.compile(r"^Episode (\d+)\s+reward:\s+(-?[\d.e+]+)\s+epsilon:\s+(-?[\d.e+-]+)", re.M)


def parse_original(text: str, ticks: int = 250) -> tuple[list[float], list[float]]:
    """Episode rewards and the epsilon each episode used, from the original's output.

    The original names an episode by its first tick (1, 251, ...) and prints the epsilon from
    before that episode's update (the previous episode's value), so the value episode ``k`` used
    is the one printed for episode ``k + 1`` (the last episode's is not printed: ``nan``).
    """
    rows = [(int(a), float(b), float(c)) for a, b, c in _EPISODE.findall(text)]
    rows.sort()
    rewards = [b for _, b, _ in rows]
    printed = [c for _, _, c in rows]
    used = [*printed[1:], float("nan")]
    if rows and rows[0][0] != 1:
        raise ValueError("the original's output does not start at episode 1")
    return rewards, used


def run_original(job: tuple[str, str, int]) -> dict[str, Any]:
    """One run of the original code (``SEED`` advances its generator): rewards and epsilons."""
    scenario, teacher, seed = job
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.txt"
        env = {**os.environ, "SEED": str(seed), "OUT": str(out)}
        started = time.perf_counter()
        subprocess.run(
            [str(ORIGINAL), ORIGINAL_SCENARIO[(scenario, teacher)]],
            env=env, check=True, capture_output=True,
        )  # fmt: skip
        rewards, epsilon = parse_original(out.read_text())
    return {
        "rewards": rewards,
        "epsilon": epsilon,
        "seconds": round(time.perf_counter() - started, 1),
    }


def _original_available() -> str | None:
    """Why the original cannot run here (``None``: it can)."""
    if not ORIGINAL.exists():
        return f"{ORIGINAL} not found"
    if shutil.which("luajit") is None:
        return "luajit not installed (apt-get install -y luajit lua-penlight)"
    if not Path("/usr/share/lua/5.1/pl").is_dir():
        return "penlight not installed (apt-get install -y lua-penlight)"
    return None


# -- main ------------------------------------------------------------------------------------------
def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def _collect(
    fn: Any, jobs: list[tuple[str, str, int]], workers: int, label: str
) -> dict[tuple[str, str, int], dict[str, Any]]:
    results: dict[tuple[str, str, int], dict[str, Any]] = {}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for job, res in zip(jobs, pool.map(fn, jobs), strict=True):
            res.update(figures(res["rewards"], res["epsilon"], DAMAGE_AFTER[job[0]]))
            results[job] = res
            print(
                f"{label:8s} {job[0]:19s} {job[1]:7s} seed {job[2]}: floor at "
                f"{res['floor_episode']}, plateau at {res['plateau_episode']}, recovery "
                f"{res['recovery'] or '-'}, mean 31-100 {res['mean_31_100']:.2f}M "
                f"({res['seconds']} s)",
                flush=True,
            )
    return results


def _summaries(results: dict[tuple[str, str, int], dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    keys = sorted({(s, t) for s, t, _ in results})
    for scenario, teacher in keys:
        runs = [v for (s, t, _), v in sorted(results.items()) if (s, t) == (scenario, teacher)]
        static = [
            v["mean_31_100"]
            for (s, t, _), v in results.items()
            if (s, t) == ("paper-static", teacher)
        ]
        base = float(np.mean(static)) if static else None
        out[f"{scenario}/{teacher}"] = _summary(runs, base)
    return out


def _jsonable(results: dict[tuple[str, str, int], dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    for (scenario, teacher, seed), v in sorted(results.items()):
        row = {"scenario": scenario, "teacher": teacher, "seed": seed}
        row.update(
            {
                k: v[k]
                for k in ("floor_episode", "plateau_episode", "recovery", "mean_31_100", "seconds")
            }
        )
        row["rewards_m"] = [round(x / 1e6, 3) for x in v["rewards"]]
        row["epsilon"] = [None if not math.isfinite(x) else round(x, 5) for x in v["epsilon"]]
        rows.append(row)
    return rows


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-7")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--teachers", default="dp,oracle")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--original", type=int, default=0, metavar="K")
    args = ap.parse_args(argv)
    seeds = _seeds(args.seeds)
    scenarios = args.scenarios.split(",")
    teachers = args.teachers.split(",")
    if args.quick:
        seeds, scenarios, teachers = [0, 1, 2], ["paper-static", "paper-gradual"], ["dp"]
    unknown = [s for s in scenarios if s not in SCENARIOS]
    if unknown:
        sys.exit(f"error: unknown scenario {unknown[0]!r} (one of {', '.join(SCENARIOS)})")
    jobs = [(s, t, seed) for s in scenarios for t in teachers for seed in seeds]
    started = time.perf_counter()
    edlc = _collect(run_edlc, jobs, args.workers, "edlc")
    summary: dict[str, Any] = {"edlc": _summaries(edlc)}
    report: dict[str, Any] = {"seeds": seeds, "runs": {"edlc": _jsonable(edlc)}}
    if args.original:
        why = _original_available()
        if why is not None:
            print(f"note: the original is not run: {why}", flush=True)
            summary["original"] = {"skipped": why}
        else:
            ojobs = [
                (s, t, seed) for s in scenarios for t in teachers for seed in range(args.original)
            ]
            original = _collect(run_original, ojobs, args.workers, "original")
            summary["original"] = _summaries(original)
            report["runs"]["original"] = _jsonable(original)
    for side, rows in summary.items():
        if "skipped" in rows:
            continue
        for key, s in rows.items():
            print(
                f"{side:8s} {key:26s} floor before 30: {s['floor_before_30']}/{s['seeds']}, "
                f"recoveries within 4 (from 20): {s['recoveries_within_4']}"
                f"/{s['recoveries_from_20']}, "
                f"mean 31-100 {s['mean_31_100']}M"
                + (
                    f" ({s['share_of_static_plateau']:.0%} of static)"
                    if "share_of_static_plateau" in s
                    else ""
                ),
                flush=True,
            )
    report["summary"] = summary
    report["seconds"] = round(time.perf_counter() - started, 1)
    print(json.dumps(report, allow_nan=False))


if __name__ == "__main__":
    main(sys.argv[1:])
