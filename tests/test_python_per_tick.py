"""How much Python a tick still runs: a ratchet on the way to none (issue 27).

The compiled engine's common path (a graph-world tick, unrecorded) still calls Python for the
school's visit, ``begin_tick``, the sample gathering and the tallies. This counts the Python
function calls made inside each tick (``sys.setprofile`` between the entry and the return of
``Simulation._tick``) and holds them under a ceiling, so that a change cannot add Python to the
hot path unnoticed. Lower :data:`CEILING` as the tick moves into the kernels; the goal is 0.
"""

from __future__ import annotations

import sys
from typing import Any

import pytest

from edlc._jit import JIT
from edlc.experiment import RunConfig, run
from edlc.sim.scenario import load_scenario

CEILING = 29
"""Most Python calls a tick may make on ``small`` (measured 2026-12-23: 25.0; paper-static: 41)."""

pytestmark = pytest.mark.skipif(not JIT, reason="counts the compiled engine's calls")


def calls_per_tick(preset: str, teachers: tuple[str, ...] = ("dp",)) -> float:
    config = RunConfig(
        scenario=load_scenario(preset, {"episodes": 2}), teachers=teachers, engine="compiled"
    )
    run(config, None)  # compiled, warm
    inside = 0
    calls = 0
    ticks = 0

    def is_tick(frame: Any) -> bool:
        code = frame.f_code
        return code.co_name == "_tick" and code.co_filename.endswith("loop.py")

    def count(frame: Any, event: str, arg: Any) -> None:
        nonlocal inside, calls, ticks
        if event == "call":
            if is_tick(frame):
                inside += 1
                ticks += 1
            elif inside:
                calls += 1
        elif event == "return" and inside and is_tick(frame):
            inside -= 1

    sys.setprofile(count)
    try:
        run(config, None)
    finally:
        sys.setprofile(None)
    assert ticks > 0
    return calls / ticks


def test_a_graph_world_tick_makes_few_python_calls() -> None:
    per_tick = calls_per_tick("small")
    assert 0 < per_tick <= CEILING, f"{per_tick:.1f} Python calls a tick (ceiling {CEILING})"
