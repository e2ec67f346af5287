"""How much Python a tick runs (issue 27): none on the common path, a ratchet on the others.

The common path (an unrecorded graph-world run on the compiled engine) plays its ticks in
compiled segments (:mod:`edlc.experiment.segments`): Python runs per segment and per episode,
not per tick. :func:`test_the_common_path_makes_no_python_call_per_tick` counts every Python
function call of a whole run (``sys.setprofile``) and holds it under one call per ten ticks.

Runs that play tick by tick (recorded ones, forks, traces) still call Python in each tick: the
school's visit, ``begin_tick``, the sample gathering, the tallies. That is counted inside each
``Simulation._tick`` and held under :data:`CEILING`, so that a change cannot add Python to the
hot path unnoticed.
"""

from __future__ import annotations

import sys
from typing import Any

import pytest

from edlc._jit import JIT
from edlc.experiment import RunConfig, run
from edlc.experiment.loop import Simulation
from edlc.sim.scenario import load_scenario

CEILING = 29
"""Most Python calls a tick may make on ``small`` (measured 2026-12-23: 25.0; paper-static: 41)."""

pytestmark = pytest.mark.skipif(not JIT, reason="counts the compiled engine's calls")


def calls_per_tick(preset: str, teachers: tuple[str, ...] = ("dp",)) -> float:
    """Python calls inside each tick of the tick-by-tick loop (``segments`` off)."""
    config = RunConfig(
        scenario=load_scenario(preset, {"episodes": 2}), teachers=teachers, engine="compiled"
    )
    warm = Simulation(config)
    warm.segments = False
    warm.play(None, None)  # compiled, warm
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

    sim = Simulation(config)
    sim.segments = False
    sys.setprofile(count)
    try:
        sim.play(None, None)
    finally:
        sys.setprofile(None)
    assert ticks > 0
    return calls / ticks


def test_a_tick_of_the_tick_by_tick_loop_makes_few_python_calls() -> None:
    per_tick = calls_per_tick("small")
    assert 0 < per_tick <= CEILING, f"{per_tick:.1f} Python calls a tick (ceiling {CEILING})"


def run_calls(ticks: int, episodes: int = 2) -> tuple[int, int]:
    """``(Python calls, ticks)`` of a whole unrecorded ``small`` run, warm (episode starts too)."""
    config = RunConfig(
        scenario=load_scenario("small", {"episodes": episodes, "ticks": ticks}),
        teachers=("dp",),
        engine="compiled",
    )
    run(config, None)  # compiled, warm
    sim = Simulation(config)
    calls = 0

    def count(frame: Any, event: str, arg: Any) -> None:
        nonlocal calls
        calls += event == "call"

    sys.setprofile(count)
    try:
        sim.play(None, None)
    finally:
        sys.setprofile(None)
    assert sim._segment_parts, "the run did not play in segments"
    return calls, episodes * ticks


def test_the_common_path_makes_no_python_call_per_tick() -> None:
    """Four times the ticks, (almost) the same Python calls: they are per episode and segment.

    Measured 2026-12-24: 2,352 calls in 2 x 1,000 ticks, 2,694 in 2 x 4,000 (the buffers growing
    a few times, the episode starts); tick by tick it is 25 calls a tick.
    """
    short, short_ticks = run_calls(1000)
    long, long_ticks = run_calls(4000)
    per_tick = (long - short) / (long_ticks - short_ticks)
    assert per_tick < 0.1, f"{per_tick:.2f} Python calls a tick ({short} -> {long} calls)"
