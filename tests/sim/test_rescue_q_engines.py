"""The RL(Q) rescue tree (``rescue-q``) three ways: compiled, batched and reference agree exactly.

Tick by tick (status, XBT reward, every robot array, reward events, samples, messages, trust, the
Q-tables and the XBT's random draws), on random small worlds, and over whole recorded runs (every
MCAP message identical, damage and mixed teachers included).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rescue_rig import Q_DESIGN, Rig, make_teacher, worlds
from test_rescue_engines import assert_same, datasets_scenario, same, small_world, snapshot

from edlc.experiment import RunConfig, run
from edlc.experiment.verify import iter_messages
from edlc.record import read_run
from edlc.sim.rescue.compiled import compiled_support
from edlc.sim.rescue.compiled_q import CompiledRescueQ, rescue_q_design
from edlc.sim.scenario import load_scenario
from edlc.xbt.errors import XbtError

Q_NODES = ("rescue-robot/return/0/move", "rescue-robot/explore/move")
ENGINES = ("batched", "reference", "compiled")


def q_rigs(graph, believed, n, seed, eps=None, kind="dp", **options) -> list[Rig]:
    """The same RL(Q) swarm once per engine, each with its own identical teacher; batched first."""
    return [
        Rig(
            engine,
            n,
            graph=graph,
            teacher=make_teacher(kind, believed, eps),
            seed=seed,
            design=Q_DESIGN,
            **options,
        )
        for engine in ENGINES
    ]


def q_state(rig: Rig) -> dict:
    """The Q-values of both move nodes and the XBT generator's state."""
    state = {"xbt_rng": json.dumps(rig.xbt_rng.bit_generator.state, sort_keys=True)}
    if rig.ticker.mode != "reference":
        for node_id in Q_NODES:
            state[node_id] = rig.ticker.q_table(node_id).values.copy()
    return state


def assert_same_q(batched: Rig, other: Rig, where: str) -> None:
    """Q-tables (shape and bytes) and the XBT draws are the batched engine's."""
    a, b = q_state(batched), q_state(other)
    assert a["xbt_rng"] == b["xbt_rng"], where
    for node_id in Q_NODES:
        if node_id in b:
            assert same(a[node_id], b[node_id]), (where, node_id)
        else:  # the reference interpreter keeps a dict of the entries met
            expected = np.full_like(a[node_id], 0.0)
            for r in range(other.arrays.node.size):
                values = other.ticker.interpreter.q_values(node_id, r)
                for (key, cand), value in values.items():
                    expected[r, key, cand] = value
            assert same(a[node_id], expected), (where, node_id)


def play(rigs: list[Rig], episodes: int, ticks: int) -> int:
    compared = 0
    for e in range(episodes):
        for rig in rigs:
            rig.begin_episode()
        b, *others = rigs
        for t in range(ticks):
            sb = snapshot(b, b.step())
            for r in others:
                where = f"{r.ticker.mode}: ep {e + 1} tick {t}"
                assert_same(sb, snapshot(r, r.step()), where)
                assert_same_q(b, r, where)
            compared += 1
    return compared


# ------------------------------------------------------------------ tick by tick
def test_the_compiled_engine_runs_rescue_q() -> None:
    rig = Rig("compiled", 3, design=Q_DESIGN)
    assert isinstance(rig.ticker, CompiledRescueQ)
    assert compiled_support(rescue_q_design(), world_kind="graph", trace=False) is None


@pytest.mark.parametrize("kind", ["dp", "oracle"])
def test_rescue_q_engines_agree_tick_by_tick_on_the_small_world(kind: str) -> None:
    graph, believed = small_world()
    rigs = q_rigs(graph, believed if kind == "dp" else graph, 9, seed=11, kind=kind)
    assert play(rigs, episodes=3, ticks=40) == 120
    b, *_ = rigs
    assert b.teacher.last_update is not None or kind == "oracle"
    learnt = b.ticker.q_table(Q_NODES[1]).values
    assert learnt.any() and learnt.shape[1] > 1  # the comparison saw Q-values learnt and grown


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    world=worlds(),
    eps=st.sampled_from([0.0, 0.4, 1.0]),
    seed=st.integers(0, 2**16),
    n=st.integers(1, 6),
    retarget=st.sampled_from([0.0, 0.1, 1.0]),
    rules=st.sampled_from([("random", True), ("first", False), ("first", True), ("random", False)]),
)
def test_rescue_q_engines_agree_on_random_worlds(world, eps, seed, n, retarget, rules) -> None:
    real, believed = world
    fallback, loop_guard = rules
    rigs = q_rigs(
        real,
        believed,
        n,
        seed,
        eps=eps,
        retarget_p=retarget,
        fallback=fallback,
        loop_guard=loop_guard,
    )
    play(rigs, episodes=2, ticks=12)


def test_reset_with_learning_forgets_q_as_the_batched_engine_does() -> None:
    graph, believed = small_world()
    rigs = q_rigs(graph, believed, 6, seed=5)
    batched, _, compiled = rigs
    rigs = [batched, compiled]
    play(rigs, episodes=1, ticks=25)
    some = np.array([1, 4], np.int64)
    for rig in rigs:
        rig.ticker.reset(some, learning=True)
    assert_same_q(batched, compiled, "after reset(some, learning=True)")
    assert not compiled.ticker.q_table(Q_NODES[1]).values[some].any()
    assert compiled.ticker.q_table(Q_NODES[1]).values.any()
    for rig in rigs:
        rig.ticker.reset()  # keeps Q
    assert_same_q(batched, compiled, "after reset()")
    play(rigs, episodes=1, ticks=10)


def test_the_compiled_q_table_is_the_batched_api() -> None:
    rig = Rig("compiled", 2, design=Q_DESIGN)
    assert rig.ticker.q_table(Q_NODES[0]).values.shape == (2, 1, 1)
    assert rig.ticker.q_table(Q_NODES[0]).initial == 0.0
    assert sorted(rig.ticker.q_tables) == sorted(
        rig.ticker._indexed.index_of(node_id) for node_id in Q_NODES
    )
    with pytest.raises(XbtError, match="not a q_choice"):
        rig.ticker.q_table("rescue-robot")
    with pytest.raises(XbtError, match="no node"):
        rig.ticker.q_table("nosuch")
    with pytest.raises(XbtError, match="whole swarm"):
        rig.ticker.tick(rig.swarm, np.array([0]))


# ------------------------------------------------------------------ whole recorded runs
def messages(path: Path) -> list[tuple[str, int, bytes]]:
    return [(topic, t, data) for topic, _, t, data in iter_messages(path)]


Q_RUNS = {
    "one teacher": ("small", {}, ("dp",), False),
    "three swarms, damage": ("paper-catastrophic", {}, ("oracle", "dp-red", "dp-black"), False),
    "mixed teachers, noisy channel": (
        "paper-gradual",
        {"channel.noise": 0.05, "students.crossover": True},
        ("dp-red", "dp-black", "braggart"),
        True,
    ),
    "original rules": ("original-rules", {}, ("dp",), False),
}


@pytest.mark.parametrize("case", sorted(Q_RUNS))
def test_a_rescue_q_run_records_the_batched_engines_messages(tmp_path: Path, case: str) -> None:
    name, overrides, teachers, mix = Q_RUNS[case]
    size = {"episodes": 4, "robots": 7, "ticks": 60, "nodes": 40, "students.controller": "q"}
    if name in ("paper-catastrophic", "original-rules"):
        overrides = {**overrides, "damage.0.after_episode": 2}
    scenario = datasets_scenario(name) if name == "original-rules" else name
    sc = load_scenario(scenario, {**size, **overrides})
    paths = {}
    for engine in ("batched", "compiled"):
        paths[engine] = tmp_path / f"{engine}.mcap"
        run(RunConfig(scenario=sc, teachers=teachers, mix=mix, engine=engine), paths[engine])
    batched, compiled = (messages(paths[e]) for e in ("batched", "compiled"))
    assert len(batched) > 200
    assert compiled == batched  # every message, byte for byte (the config says the engine)
    config = read_run(paths["compiled"]).config
    assert config["engine"] == "compiled" and json.loads(config["design"])["name"] == "rescue-q"


def test_auto_picks_the_compiled_engine_for_rescue_q() -> None:
    from edlc.experiment.parts import build_parts

    q = load_scenario("small", {"robots": 40, "students.controller": "q"})
    assert isinstance(build_parts(RunConfig(scenario=q)).swarms[0].ticker, CompiledRescueQ)
    traced = build_parts(RunConfig(scenario=q, trace_xbt=True)).swarms[0].ticker
    assert traced.mode == "batched"


def test_the_compiled_rl_q_engine_refuses_the_physics_world() -> None:
    from edlc.experiment.parts import build_parts

    sc = load_scenario("small", {"robots": 3, "students.controller": "q", "world": "physics"})
    with pytest.raises(XbtError, match="RL\\(Q\\) engine runs the graph world only"):
        build_parts(RunConfig(scenario=sc, engine="compiled"))
    assert build_parts(RunConfig(scenario=sc)).swarms[0].ticker.mode != "compiled"


NO_JIT_CHILD = """
import sys
from edlc._jit import JIT
from edlc.experiment import RunConfig, run
from edlc.experiment.verify import iter_messages
from edlc.sim.rescue.compiled_q import CompiledRescueQ
from edlc.sim.scenario import load_scenario
assert not JIT
sc = load_scenario("small", {"episodes": 2, "robots": 5, "ticks": 30, "students.controller": "q"})
found = []
for engine in ("compiled", "batched"):
    path = f"{sys.argv[1]}/{engine}.mcap"
    run(RunConfig(scenario=sc, engine=engine), path)
    found.append([(topic, t, data) for topic, _, t, data in iter_messages(path)])
assert CompiledRescueQ.jit is False
print(len(found[0]), found[0] == found[1])
"""


def test_without_jit_the_rl_q_kernel_runs_as_python_with_the_same_messages(tmp_path) -> None:
    proc = subprocess.run(
        [sys.executable, "-c", NO_JIT_CHILD, str(tmp_path)],
        env={**os.environ, "EDLC_NO_JIT": "1"},
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    count, equal = proc.stdout.split()[-2:]
    assert int(count) > 100 and equal == "True"
