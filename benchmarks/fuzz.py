"""Fuzz benchmark: N damaged recordings and M malformed inputs, counted by outcome.

Every case is a seed (the same mutations as ``tests/fuzz``, :mod:`edlc.testing.fuzz`): a damaged
copy of a stored fixture read as users read it, or a malformed scenario / design / sweep loaded as
the CLI loads it. Outcomes: ``read``/``accepted``, ``error`` (an ``EdlcError``: the CLI's one
``error:`` line), ``crash`` (any other exception: a bug; its seed and type are listed) and ``hang``
(over the time bound).

Usage: ``.venv/bin/python benchmarks/fuzz.py [--mcap N] [--inputs M] [--workers W]``
(defaults 10000, 1000, 2). The last line is JSON.
"""

from __future__ import annotations

import json
import multiprocessing
import signal
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ["static", "traced", "physics", "catastrophic", "multi-teacher"]
INPUTS = {
    "scenario": ["datasets/scenarios/paper-static.toml", "datasets/scenarios/catastrophic.toml"],
    "xbt": ["edlc/data/xbt/rescue.json", "edlc/data/xbt/rescue-q.json"],
    "sweep": ["datasets/sweeps/tiny.toml", "datasets/sweeps/paper.toml"],
}
BOUND_SECONDS = 20


class _Hang(Exception):
    pass


def _alarm(signum: int, frame: Any) -> None:
    raise _Hang


def _case(job: tuple[str, int]) -> tuple[str, str, str, int, str]:
    """Run one case: ``(family, kind, outcome, seed, detail)``."""
    from edlc.testing.fuzz import (
        INPUT_KINDS,
        exercise_input,
        exercise_run,
        mutate_input,
        mutate_mcap,
    )

    family, seed = job
    rng = np.random.default_rng(seed)
    signal.signal(signal.SIGALRM, _alarm)
    with tempfile.TemporaryDirectory() as tmp:
        if family == "mcap":
            name = FIXTURES[seed % len(FIXTURES)]
            kind, data = mutate_mcap(
                (ROOT / "datasets/fixtures" / f"{name}.mcap").read_bytes(), rng
            )
            path = Path(tmp) / "case.mcap"
            path.write_bytes(data)
            run = exercise_run
        else:
            kind = INPUT_KINDS[seed % len(INPUT_KINDS)]
            good = ROOT / INPUTS[kind][(seed // len(INPUT_KINDS)) % len(INPUTS[kind])]
            suffix, data = mutate_input(kind, good, rng)
            path = Path(tmp) / f"case{suffix}"
            path.write_bytes(data)

            def run(p: Path) -> str:
                return exercise_input(kind, p)

        signal.alarm(BOUND_SECONDS)
        try:
            result = run(path)
            outcome = "error" if result.startswith("error:") else "ok"
            detail = ""
        except _Hang:
            outcome, detail = "hang", f"over {BOUND_SECONDS} s"
        except Exception as exc:
            outcome, detail = "crash", f"{type(exc).__name__}: {str(exc)[:200]}"
        finally:
            signal.alarm(0)
    return family, kind, outcome, seed, detail


def main(argv: list[str]) -> None:
    def option(name: str, default: int) -> int:
        return int(argv[argv.index(name) + 1]) if name in argv else default

    n_mcap, n_inputs = option("--mcap", 10_000), option("--inputs", 1_000)
    workers = option("--workers", 2)
    jobs = [("mcap", s) for s in range(n_mcap)] + [("input", s) for s in range(n_inputs)]
    started = time.perf_counter()
    counts: Counter[tuple[str, str, str]] = Counter()
    crashes: list[dict[str, Any]] = []
    with multiprocessing.get_context("fork").Pool(workers) as pool:
        for family, kind, outcome, seed, detail in pool.imap_unordered(_case, jobs, chunksize=8):
            counts[(family, kind, outcome)] += 1
            if outcome in ("crash", "hang"):
                crashes.append({"family": family, "kind": kind, "seed": seed, "detail": detail})
                print(f"{outcome}: {family} {kind} seed {seed}: {detail}", flush=True)
    seconds = time.perf_counter() - started
    by_family: dict[str, Counter[str]] = {}
    for (family, kind, outcome), n in sorted(counts.items()):
        by_family.setdefault(family, Counter())[outcome] += n
        print(f"{family:>6} {kind:>14} {outcome:>6}: {n}")
    summary = {
        "benchmark": "fuzz",
        "mcap_cases": n_mcap,
        "input_cases": n_inputs,
        "workers": workers,
        "seconds": round(seconds, 1),
        "outcomes": {f: dict(c) for f, c in by_family.items()},
        "by_kind": {f"{f}/{k}/{o}": n for (f, k, o), n in sorted(counts.items())},
        "crashes": sum(n for (_, _, o), n in counts.items() if o == "crash"),
        "hangs": sum(n for (_, _, o), n in counts.items() if o == "hang"),
        "crash_list": crashes[:50],
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main(sys.argv[1:])
