"""Sweep benchmark: ``edlc sweep datasets/sweeps/paper-seeds.toml --workers 2``, per engine.

The spec's 60 recorded runs (three paper scenarios x {oracle, dp} x 10 seeds, 20 robots, 30
episodes x 100 ticks) are run twice, once with ``engine = "compiled"`` and once with
``engine = "batched"`` (a copy of the spec with that line, into a temporary folder), each as a
fresh ``edlc sweep`` process with two pool workers: the wall time of the whole command, what a
user waits for. Both sweeps must give the same results table (the engines' results are identical).

Usage: ``.venv/bin/python benchmarks/sweep.py [--quick] [--workers N]``. ``--quick`` runs the first
8 points only (``--limit 8``). The last line is JSON.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "datasets" / "sweeps" / "paper-seeds.toml"
EDLC = Path(sys.executable).with_name("edlc")


def _sweep(engine: str, workers: int, limit: int | None, tmp: Path) -> dict[str, float | int]:
    spec = tmp / f"paper-seeds-{engine}.toml"
    lines = SPEC.read_text().splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("[grid]"))
    lines.insert(at, f'engine = "{engine}"\n')
    spec.write_text("\n".join(lines) + "\n")
    out = tmp / engine
    cmd = [str(EDLC), "sweep", str(spec), "--workers", str(workers), "-o", str(out), "--quiet"]
    if limit is not None:
        cmd += ["--limit", str(limit)]
    started = time.perf_counter()
    subprocess.run(cmd, check=True)
    wall = time.perf_counter() - started
    results = pd.read_csv(out / "results.csv")
    return {"wall_seconds": round(wall, 2), "runs": len(results), "results": results}


def main(argv: list[str]) -> None:
    quick = "--quick" in argv
    workers = int(argv[argv.index("--workers") + 1]) if "--workers" in argv else 2
    limit = 8 if quick else None
    with tempfile.TemporaryDirectory() as tmp:
        rows = {e: _sweep(e, workers, limit, Path(tmp)) for e in ("compiled", "batched")}
    compiled, batched = rows["compiled"], rows["batched"]
    keep = [c for c in compiled["results"].columns if "seconds" not in c and c != "path"]
    same = compiled["results"][keep].equals(batched["results"][keep])
    summary = {
        "spec": str(SPEC.relative_to(ROOT)),
        "workers": workers,
        "points": compiled["runs"],
        "compiled_seconds": compiled["wall_seconds"],
        "batched_seconds": batched["wall_seconds"],
        "speedup": round(batched["wall_seconds"] / compiled["wall_seconds"], 2),
        "same_results": bool(same),
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main(sys.argv[1:])
