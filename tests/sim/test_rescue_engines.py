"""The rescue tree three ways: the compiled kernel, the batched evaluator and the reference
interpreter agree exactly.

Tick by tick on the same world (status, reward, every robot array, reward events, messages, the
samples handed to teachers, trust), and over whole recorded runs (every MCAP message identical).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from rescue_rig import Rig, make_teacher, worlds

from edlc.experiment import RunConfig, run
from edlc.record import read_run
from edlc.sim.rescue.samples import Samples
from edlc.sim.scenario import load_scenario


def snapshot(rig: Rig, step) -> dict:
    """Everything observable after a tick."""
    a, school, buf = rig.arrays, rig.school, rig.swarm.samples
    valid = np.arange(buf.capacity)[None, :] < buf.count[:, None]
    handed = sorted(school.handed, key=lambda h: h[0])
    batches = [b for _, b in handed]
    joined = Samples.concat(batches) if batches else None
    return {
        "status": step.status,
        "reward": step.reward,
        "events": (step.robot, step.kind, step.value),
        **{f"arrays.{k}": v.copy() for k, v in vars(a).items()},
        "samples.count": buf.count.copy(),
        "samples": tuple(getattr(buf, f)[valid] for f in ("tick", "src", "dst", "cost", "failed")),
        "messages": {k: list(v) for k, v in vars(school.messages).items()},
        "handed.teachers": sorted({t for t, _ in handed}),
        "handed": None if joined is None else joined.to_arrays(),
        "trust": school.trust.copy(),
        "book": [p.next_hop.tobytes() for p in school.book.plans],
    }


def same(a, b) -> bool:
    """Equal values, dtypes and bytes (so -0.0 is not 0.0, as in a recording)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def assert_same(x, y, where: str) -> None:
    assert x.keys() == y.keys()
    for key in x:
        a, b = x[key], y[key]
        if isinstance(a, dict):
            assert a.keys() == b.keys(), (where, key)
            for k in a:
                assert same(a[k], b[k]), (where, key, k, a[k], b[k])
        elif isinstance(a, tuple | list):
            assert len(a) == len(b), (where, key)
            for u, v in zip(a, b, strict=True):
                assert same(u, v), (where, key, u, v)
        else:
            assert same(a, b), (where, key, a, b)


def build_pair(graph, believed, n, seed, eps=None, kind="dp", **options):
    """The same swarm once per engine (each with its own, identical teacher); batched first."""
    return [
        Rig(engine, n, graph=graph, teacher=make_teacher(kind, believed, eps), seed=seed, **options)
        for engine in ("batched", "reference", "compiled")
    ]


def play_both(rigs, episodes: int, ticks: int) -> int:
    compared = 0
    for e in range(episodes):
        for rig in rigs:
            rig.begin_episode()
        b, *others = rigs
        for r in others:
            assert b.teacher.model == r.teacher.model and b.teacher.epsilon == r.teacher.epsilon
        for t in range(ticks):
            sb = snapshot(b, b.step())
            for r in others:
                assert_same(sb, snapshot(r, r.step()), f"{r.ticker.mode}: ep {e + 1} tick {t}")
            compared += 1
    return compared


def small_world(seed: int = 3):
    sc = load_scenario("small")
    graph = sc.generate_graph(np.random.default_rng(seed))
    believed = sc.teacher_map.apply(graph, np.random.default_rng(seed + 1))
    return graph, believed


@pytest.mark.parametrize("kind", ["dp", "oracle"])
def test_ticker_outputs_agree_tick_by_tick_on_the_small_world(kind: str) -> None:
    graph, believed = small_world()
    rigs = build_pair(graph, believed if kind == "dp" else graph, 9, seed=11, kind=kind)
    assert play_both(rigs, episodes=3, ticks=40) == 120
    b, *_ = rigs
    # the comparison saw every kind of event
    assert b.teacher.last_update is not None


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    world=worlds(),
    eps=st.sampled_from([0.0, 0.4, 1.0]),
    seed=st.integers(0, 2**16),
    n=st.integers(1, 6),
    retarget=st.sampled_from([0.0, 0.1, 1.0]),
    rules=st.sampled_from([("random", True), ("first", False), ("first", True), ("random", False)]),
)
def test_engines_agree_on_random_worlds(world, eps, seed, n, retarget, rules) -> None:
    real, believed = world
    fallback, loop_guard = rules
    rigs = build_pair(
        real,
        believed,
        n,
        seed,
        eps=eps,
        retarget_p=retarget,
        fallback=fallback,
        loop_guard=loop_guard,
    )
    play_both(rigs, episodes=2, ticks=12)


# ------------------------------------------------------------------ whole recorded runs
def mcap_messages(path) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        return [
            (c.topic, m.log_time, bytes(m.data))
            for _, c, m in reader.iter_messages(log_time_order=False)
        ]


def mcap_run_config(path) -> dict:
    return read_run(path).config


@pytest.mark.parametrize("trace", [False, True])
def test_a_small_run_records_the_same_messages_with_either_engine(tmp_path, trace: bool) -> None:
    sc = load_scenario("small", {"episodes": 3, "robots": 6, "ticks": 40})
    paths = {}
    for engine in ("batched", "reference"):
        paths[engine] = tmp_path / f"{engine}.mcap"
        run(RunConfig(scenario=sc, engine=engine, trace_xbt=trace), paths[engine])
    batched, reference = (mcap_messages(paths[e]) for e in ("batched", "reference"))
    assert len(batched) == len(reference) > 100
    assert batched == reference  # every message, byte for byte; only the config differs:
    cb, cr = (mcap_run_config(paths[e]) for e in ("batched", "reference"))
    assert (cb.pop("engine"), cr.pop("engine")) == ("batched", "reference")
    assert cb == cr
    rb, rr = read_run(paths["batched"]), read_run(paths["reference"])
    topics = {"/swarm/state", "/rewards", "/messages", "/episodes", "/samples"}
    topics |= {"/xbt/trace"} if trace else set()
    assert topics <= set(rb.topics)
    for topic in topics:
        assert len(rb.frame(topic))
        pd.testing.assert_frame_equal(rb.frame(topic), rr.frame(topic))


COMPILED_RUNS = {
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


@pytest.mark.parametrize("case", sorted(COMPILED_RUNS))
def test_the_compiled_engine_records_the_batched_engines_messages(tmp_path, case: str) -> None:
    name, overrides, teachers, mix = COMPILED_RUNS[case]
    size = {"episodes": 4, "robots": 7, "ticks": 60, "nodes": 40}
    if name in ("paper-catastrophic", "original-rules"):
        overrides = {**overrides, "damage.0.after_episode": 2}
    scenario = datasets_scenario(name) if name == "original-rules" else name
    sc = load_scenario(scenario, {**size, **overrides})
    paths = {}
    for engine in ("batched", "compiled"):
        paths[engine] = tmp_path / f"{engine}.mcap"
        config = RunConfig(scenario=sc, teachers=teachers, mix=mix, engine=engine)
        run(config, paths[engine])
    batched, compiled = (mcap_messages(paths[e]) for e in ("batched", "compiled"))
    assert len(batched) > 200
    assert compiled == batched
    assert read_run(paths["compiled"]).config["engine"] == "compiled"


def datasets_scenario(name: str):
    from pathlib import Path

    return Path(__file__).resolve().parents[2] / "datasets" / "scenarios" / f"{name}.toml"


def test_auto_picks_the_compiled_engine_where_it_applies() -> None:
    from edlc.experiment.parts import build_parts

    sc = load_scenario("small", {"robots": 3})
    assert build_parts(RunConfig(scenario=sc)).swarms[0].ticker.mode == "compiled"
    traced = build_parts(RunConfig(scenario=sc, trace_xbt=True)).swarms[0].ticker
    assert traced.mode == "reference"  # 3 robots: the per-agent loop
    q = load_scenario("small", {"robots": 40, "students.controller": "q"})
    assert build_parts(RunConfig(scenario=q)).swarms[0].ticker.mode == "compiled"  # (RL(Q) too)


@pytest.mark.parametrize(
    ("overrides", "trace", "message"),
    [
        (
            {"students.controller": "q", "world": "physics"},
            False,
            "RL\\(Q\\) engine runs the graph",
        ),
        ({"world": "physics"}, True, "does not record /xbt/trace"),
        ({}, True, "does not record /xbt/trace"),
    ],
)
def test_the_compiled_engine_refuses_what_it_cannot_run(overrides, trace, message) -> None:
    from edlc.experiment.parts import build_parts
    from edlc.xbt.errors import XbtError

    sc = load_scenario("small", {"robots": 3, **overrides})
    with pytest.raises(XbtError, match=message):
        build_parts(RunConfig(scenario=sc, trace_xbt=trace, engine="compiled"))
