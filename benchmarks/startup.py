"""Benchmark of the CLI's start-up: ``edlc --help`` and ``edlc simulate --help``, fresh processes.

Each figure is the best wall time of ``--repeat`` runs (default 5) of a new process, so the disk
cache is warm and the load of the machine counts as little as it can:

* ``help_s``: ``edlc --help`` (the console script; the goal of issue 27 is under 0.3 s);
* ``simulate_help_s``: ``edlc simulate --help``;
* ``import_app_s``: ``python -c "import edlc.cli.app"`` (what every command pays before it runs);
* ``floor_python_s`` and ``floor_typer_s``: ``python -c pass`` and ``python -c "import typer"``,
  what no command can go below.

``heavy_at_import`` lists the heavy libraries (numpy, pandas, mcap, numba) that importing the app
loads: it should be empty (``tests/test_cli_startup.py`` checks it; no test times it).

Usage: ``.venv/bin/python benchmarks/startup.py [--repeat N]``. The last line is JSON.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

HEAVY = ("numpy", "pandas", "mcap", "numba")


def best_of(command: list[str], repeat: int) -> float:
    """The best wall time of ``repeat`` runs of ``command`` (output discarded), in seconds."""
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        times.append(time.perf_counter() - started)
    return round(min(times), 3)


def heavy_at_import() -> list[str]:
    """The heavy libraries a fresh ``import edlc.cli.app`` loads."""
    probe = "import sys, edlc.cli.app; print(' '.join(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return sorted({m.split(".")[0] for m in done.stdout.split()} & set(HEAVY))


def main(argv: list[str]) -> None:
    repeat = int(argv[argv.index("--repeat") + 1]) if "--repeat" in argv else 5
    edlc = str(Path(sys.executable).with_name("edlc"))
    python = sys.executable
    cases = {
        "help_s": [edlc, "--help"],
        "simulate_help_s": [edlc, "simulate", "--help"],
        "import_app_s": [python, "-c", "import edlc.cli.app"],
        "floor_python_s": [python, "-c", "pass"],
        "floor_typer_s": [python, "-c", "import typer"],
    }
    summary: dict[str, object] = {}
    for key, command in cases.items():
        summary[key] = best_of(command, repeat)
        shown = " ".join([Path(command[0]).name, *command[1:]])
        print(f"{key:>16}: {summary[key]:.3f} s  ({shown}, best of {repeat})", flush=True)
    summary["heavy_at_import"] = heavy_at_import()
    print(json.dumps({"benchmark": "startup", "repeat": repeat, "summary": summary}))


if __name__ == "__main__":
    main(sys.argv[1:])
