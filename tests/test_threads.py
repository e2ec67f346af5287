"""The tick kernel on several threads: the same bits as the serial path, for any thread count.

A graph-world swarm in compiled segments ticks its tree in blocks of robots on numba's threads
(:func:`~edlc.sim.rescue.kernels.rescue_tick_blocks`) from 512 robots, or when asked
(``--threads N``, ``EDLC_THREADS``). Here:

* whole recordings made in fresh processes with ``NUMBA_NUM_THREADS`` 1, 2 and 4 (the serial
  path, then the blocks on 2 and 4 threads) are the same bytes;
* in process, the blocks against the serial path on rich configs (mixes, damage, crossover,
  ``report_all``) and random worlds: the episode results and a full snapshot of the simulation;
* the bound the event and sample buffers are sized by (:func:`~edlc.sim.rescue.kernels.
  max_events_per_robot`) holds on worlds with phantom edges, damage and exploration;
* a bad ``--threads`` is one line.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from edlc._jit import JIT
from edlc.cli.app import app
from edlc.experiment import RunConfig, threads
from edlc.experiment.loop import Simulation
from edlc.experiment.snapshot import capture_npz
from edlc.experiment.threads import PARALLEL_MIN_ROBOTS, parallel_tree
from edlc.sim.rescue import compiled
from edlc.sim.rescue.kernels import max_events_per_robot
from edlc.sim.scenario import load_scenario

needs_jit = pytest.mark.skipif(not JIT, reason="the parallel blocks need numba")


@pytest.fixture
def chosen() -> Iterator[Any]:
    """Set the threads for a test; back to the environment's choice afterwards."""
    yield threads.set_threads
    threads.set_threads(None)


def _played(config: RunConfig, choice: str | int) -> Simulation:
    threads.set_threads(choice)
    sim = Simulation(config)
    sim.play(None, None)
    parts = sim._segment_parts
    assert parts, "the run did not play in segments"
    assert all(part.parallel == (choice != 1) for part in parts)
    return sim


def assert_blocks_play_the_serial_run(config: RunConfig) -> None:
    serial, blocks = _played(config, 1), _played(config, 2)
    assert blocks.episodes == serial.episodes
    assert capture_npz(blocks, 0, []) == capture_npz(serial, 0, [])


def small(**overrides: Any) -> Any:
    return load_scenario("small", {"episodes": 3, **overrides})


@pytest.mark.parametrize(
    ("teachers", "mix", "overrides"),
    [
        (("dp",), False, {}),
        (("oracle", "dp", "dp-black"), True, {"robots": 600, "ticks": 30}),
        (("braggart", "dp-red"), True, {"students.crossover": True, "students.report_all": True}),
        (("dp",), False, {"robots": 300, "nodes": 36, "damage": [
            {"after_episode": 1, "p_delete": 0.3, "p_add": 0.1, "cost_noise": 0.5}]}),
    ],
)  # fmt: skip
def test_blocks_play_the_serial_run(chosen, teachers, mix, overrides) -> None:
    config = RunConfig(scenario=small(**overrides), teachers=teachers, mix=mix, engine="compiled")
    assert_blocks_play_the_serial_run(config)


@settings(
    max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    robots=st.integers(1, 600),
    nodes=st.integers(20, 40),
    seed=st.integers(0, 2**16),
    explore=st.booleans(),
    fallback=st.sampled_from(["random", "first"]),
)
def test_blocks_play_the_serial_run_on_random_worlds(
    chosen, robots, nodes, seed, explore, fallback
) -> None:
    scenario = small(
        robots=robots, nodes=nodes, seed=seed, episodes=2, ticks=25,
        **{"students.explore": explore, "students.fallback": fallback},
    )  # fmt: skip
    assert_blocks_play_the_serial_run(RunConfig(scenario=scenario, teachers=("dp", "dp-black"),
                                                mix=True, engine="compiled"))  # fmt: skip


CHILD = """
import hashlib, io, json, sys
from edlc.experiment import RunConfig, run
from edlc.experiment.loop import Simulation
from edlc.sim.scenario import load_scenario
import numba
overrides = json.loads(sys.argv[1])
buf = io.BytesIO()
config = RunConfig(scenario=load_scenario("small", overrides), teachers=("oracle", "dp"), mix=True)
run(config, buf)
digest = hashlib.sha256(buf.getvalue()).hexdigest()
print(json.dumps({"threads": numba.get_num_threads(), "sha256": digest}))
"""


def _recorded_in_a_process(threads_: int, overrides: dict[str, Any]) -> dict[str, Any]:
    env = {**os.environ, "NUMBA_NUM_THREADS": str(threads_)}
    env.pop("EDLC_THREADS", None)  # auto
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(overrides)],
        env=env, capture_output=True, text=True, timeout=900, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@needs_jit
def test_recordings_are_the_same_bytes_on_1_2_and_4_threads() -> None:
    damage = {"after_episode": 1, "p_delete": 0.05, "p_add": 0.02, "cost_noise": 0.2}
    overrides = {"robots": PARALLEL_MIN_ROBOTS + 76, "nodes": 40, "episodes": 3, "ticks": 30,
                 "damage": [damage]}  # fmt: skip
    got = {n: _recorded_in_a_process(n, overrides) for n in (1, 2, 4)}
    assert [got[n]["threads"] for n in (1, 2, 4)] == [1, 2, 4]
    assert got[1]["sha256"] == got[2]["sha256"] == got[4]["sha256"]


def test_auto_takes_the_blocks_for_large_swarms_only(chosen, monkeypatch) -> None:
    monkeypatch.delenv("EDLC_THREADS", raising=False)
    chosen(None)
    several = JIT and threads._most_threads() > 1
    assert parallel_tree(PARALLEL_MIN_ROBOTS) == several
    assert not parallel_tree(PARALLEL_MIN_ROBOTS - 1)
    chosen(1)
    assert not parallel_tree(10 * PARALLEL_MIN_ROBOTS)
    monkeypatch.setenv("EDLC_THREADS", "1")
    chosen(None)
    assert not parallel_tree(10 * PARALLEL_MIN_ROBOTS)


@pytest.mark.parametrize(
    "bad",
    ["0", "-2", "two", pytest.param("100000", marks=needs_jit)],  # (more than numba has)
)
def test_a_bad_thread_count_is_one_line(bad) -> None:
    result = CliRunner().invoke(app, ["simulate", "-s", "small", "--no-record", "--threads", bad])
    assert result.exit_code != 0
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: threads"), result.output
    assert "Traceback" not in result.output


@settings(max_examples=6, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    extra=st.sampled_from([0.0, 3.0, 9.0]),
    explore=st.booleans(),
    q=st.booleans(),
)
def test_no_robot_exceeds_the_event_bound_in_a_tick(seed, extra, explore, q) -> None:
    """Phantom edges in the teachers' maps (planned hops that fail), damage and exploration."""
    scenario = small(
        robots=30, nodes=30, seed=seed, episodes=3, ticks=40,
        damage=[{"after_episode": 1, "p_delete": 0.3, "p_add": 0.2, "cost_noise": 0.5}],
        **{"teacher_map.extra_degree": extra, "students.explore": explore,
           **({"students.controller": "q"} if q else {})},
    )  # fmt: skip
    most = [0]
    from edlc.sim.rescue.compiled_q import CompiledRescueQ

    def counting(original: Any) -> Any:
        def counted(self: Any, ctx: Any, agents: Any = None) -> Any:
            before = len(ctx.events._robots)
            out = original(self, ctx, agents)
            added = ctx.events._robots[before:]
            if added:
                most[0] = max(most[0], int(np.bincount(np.concatenate(added)).max()))
            return out

        return counted

    engine = CompiledRescueQ if q else compiled.CompiledRescue
    original = engine.tick
    engine.tick = counting(original)  # type: ignore[method-assign]
    try:
        sim = Simulation(
            RunConfig(scenario=scenario, teachers=("oracle", "dp"), mix=True, engine="compiled")
        )
        sim.segments = False
        sim.play(None, None)
    finally:
        engine.tick = original  # type: ignore[method-assign]
    assert most[0] >= 1
    graph = sim.world.graph
    assert most[0] <= max_events_per_robot(int(graph.out_degree().max()))
