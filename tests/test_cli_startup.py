"""``edlc --help`` loads only typer: no numpy, pandas, mcap or numba at start-up.

What keeps ``edlc --help`` fast (``benchmarks/startup.py`` times it): the command modules import
the engine and the heavy libraries inside the commands. Each check runs in a fresh interpreter,
because the suite itself has long imported all of them.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("numpy", "pandas", "mcap", "numba")
ENGINE = ("edlc.record", "edlc.experiment", "edlc.sim", "edlc.teachers", "edlc.lifecycle")

_PROBE = """
import json, sys
import edlc.cli.app
args = {args!r}
if args:
    try:
        edlc.cli.app.app(args, prog_name="edlc")
    except SystemExit as exc:
        assert exc.code in (0, None), exc.code
print(json.dumps(sorted(sys.modules)))
"""


def loaded_after(args: list[str]) -> set[str]:
    """The modules a fresh interpreter holds after importing the app (and running ``args``)."""
    done = subprocess.run(
        [sys.executable, "-c", _PROBE.format(args=args)],
        capture_output=True,
        text=True,
        check=True,
    )
    return set(json.loads(done.stdout.strip().splitlines()[-1]))


def heavy_in(modules: set[str]) -> list[str]:
    roots = {name.split(".")[0] for name in modules}
    engine = [m for m in modules if any(m == e or m.startswith(e + ".") for e in ENGINE)]
    return sorted(r for r in roots if r in HEAVY) + sorted(engine)


def test_importing_the_app_loads_no_heavy_library() -> None:
    modules = loaded_after([])
    assert "edlc.cli.app" in modules and "edlc.cli.simulate" in modules
    assert heavy_in(modules) == []


@pytest.mark.parametrize("args", [["--help"], ["simulate", "--help"], ["replay", "--help"]])
def test_help_pages_load_no_heavy_library(args: list[str]) -> None:
    assert heavy_in(loaded_after(args)) == []
