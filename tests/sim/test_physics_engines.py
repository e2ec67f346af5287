"""The rescue tree in the physics world three ways: compiled, batched and reference agree exactly.

A move there stays RUNNING over several ticks, so the engines must also agree on the XBT's memory:
which robots resume which branch, the candidate list a resumed move goes on with after a timeout,
the return branch failing on to the explore branch. Compared tick by tick (statuses, every robot
array, reward events, the sample buffers and what is handed to the teacher, the world's driving
state and the bodies' positions), on small worlds with short timeouts, crowds and damage, and over
whole recorded runs (every MCAP message identical).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rescue_rig import DECISIONS, DESIGN, make_teacher, worlds

from edlc._jit import JIT
from edlc.codes import Activity, RewardKind
from edlc.experiment import RunConfig, run
from edlc.experiment.verify import iter_messages
from edlc.record import read_run
from edlc.sim.graph import NavGraph
from edlc.sim.rescue import RescueSwarm, leaf_registry
from edlc.sim.rescue.compiled import rescue_engine
from edlc.sim.rescue.samples import Samples
from edlc.sim.scenario import Scenario, load_scenario
from edlc.sim.scenario.model import DamageEvent
from edlc.sim.worlds.graph import GraphWorld
from edlc.sim.worlds.physics import PhysicsTerrain
from edlc.teachers.school import School
from edlc.xbt.nodes import Status

ENGINES = ("batched", "compiled", "reference")
_RUN, _FAIL = int(Status.RUNNING), int(Status.FAILED)
_DRIVES = ("active", "arrived", "blocked", "src", "dst", "start_tick", "last_tick", "steps")


class PhysicsRig:
    """One swarm in its own physics world on ``graph``, ticked through the rescue XBT."""

    def __init__(self, engine: str, n: int, graph: NavGraph, teacher, seed: int, **options):
        physics = options.pop("physics", {})
        self.graph_world = GraphWorld(graph)
        scenario = Scenario.model_validate(
            {"name": "t", "nodes": graph.n_nodes, "world": "physics", "physics": physics}
        )
        self.world = PhysicsTerrain(self.graph_world, scenario).for_swarm(n)
        seeds = np.random.SeedSequence(seed).spawn(4)
        self.teacher = teacher
        self.school = School(
            [teacher], n, np.random.default_rng(seeds[0]), group_nodes=(DECISIONS[0], DECISIONS[-1])
        )
        self.swarm = RescueSwarm(
            self.world, n, self.school, np.random.default_rng(seeds[1]), **options
        )
        self.ticker = rescue_engine(
            DESIGN.root,
            leaf_registry(go=self.world.go_leaves()),
            n,
            np.random.default_rng(seeds[2]),
            mode=engine,
            world_kind="physics",
        )
        assert self.ticker.mode == engine
        self.damage_rng = np.random.default_rng(seeds[3])
        self.tick = 0

    def damage(self, event: DamageEvent) -> None:
        self.graph_world.apply_damage(event, self.damage_rng, "periodic")
        self.world.graph_changed()

    def step(self) -> dict:
        """One tick (XBT, then the physics); everything observable after it."""
        swarm, world = self.swarm, self.world
        swarm.begin_tick(self.tick)
        status, _ = self.ticker.tick(swarm)
        status = status.copy()
        robot, kind, value = swarm.events.arrays()
        world.after_tick(swarm)
        self.tick += 1
        buf = swarm.samples
        valid = np.arange(buf.capacity)[None, :] < buf.count[:, None]
        handed = sorted(self.school.handed, key=lambda h: h[0])  # (reference: one per robot)
        joined = Samples.concat([b for _, b in handed]).to_arrays() if handed else {}
        return {
            "status": status,
            "events": (robot, kind, value),
            **{f"arrays.{k}": v.copy() for k, v in vars(swarm.arrays).items()},
            "samples.count": buf.count.copy(),
            "samples": tuple(
                getattr(buf, f)[valid] for f in ("tick", "src", "dst", "cost", "failed", "teacher")
            ),
            "handed.teachers": np.array(sorted({t for t, _ in handed}), np.int64),
            "handed": tuple(joined[k] for k in sorted(joined)),
            **{f"world.{k}": getattr(world, k).copy() for k in _DRIVES},
            "world.pos": world.pos.copy(),
            "world.counts": np.array([world.moves, world.failures]),
        }


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def assert_same(x: dict, y: dict, where: str) -> None:
    assert x.keys() == y.keys()
    for key, a in x.items():
        b = y[key]
        if isinstance(a, tuple):
            assert len(a) == len(b), (where, key)
            assert all(_same(u, v) for u, v in zip(a, b, strict=True)), (where, key, a, b)
        else:
            assert _same(a, b), (where, key, a, b)


class Paths:
    """How often the comparison saw the RUNNING paths (from the batched rig's ticks)."""

    def __init__(self) -> None:
        self.running = self.resumed_failures = self.failed_on = self.return_to_explore = 0

    def count(self, before: np.ndarray, after: dict) -> None:
        status, (robot, kind, _) = after["status"], after["events"]
        failed = np.zeros(status.size, bool)
        failed[robot[kind == int(RewardKind.FAILURE)]] = True
        resumed = failed & (before == _RUN)  # a drive under way failed (timeout, blocked)
        self.running += int((status == _RUN).sum())
        self.resumed_failures += int(resumed.sum())
        self.failed_on += int((resumed & (status == _RUN)).sum())  # ... and the next one started
        carrying = after["arrays.carrying"]
        exploring = after["arrays.activity"] == int(Activity.EXPLORE)
        self.return_to_explore += int((resumed & carrying & exploring).sum())


def play(rigs: list[PhysicsRig], ticks: int, damage: DamageEvent | None = None) -> Paths:
    """Tick the rigs side by side (an episode every 20 ticks, damage before it); compare."""
    paths = Paths()
    status = np.zeros(rigs[0].swarm.n_robots, np.int8)
    for t in range(ticks):
        if t % 20 == 0:
            for rig in rigs:
                if damage is not None and t:
                    rig.damage(damage)
                rig.school.begin_episode(t // 20 + 1, rig.swarm)
        first, *others = (rig.step() for rig in rigs)
        for rig, seen in zip(rigs[1:], others, strict=True):
            assert_same(first, seen, f"{rig.ticker.mode}: tick {t}")
        paths.count(status, first)
        status = first["status"]
    return paths


def small_graph(seed: int = 3) -> tuple[NavGraph, NavGraph]:
    sc = load_scenario("small")
    graph = sc.generate_graph(np.random.default_rng(seed))
    return graph, sc.teacher_map.apply(graph, np.random.default_rng(seed + 1))


CROWDED = {"substeps": 8, "timeout_ticks": 3, "speed": 40.0}
DAMAGE = DamageEvent(every=1, p_delete=0.3, p_add=0.1)


@pytest.mark.parametrize("kind", ["dp", "oracle"])
def test_engines_agree_tick_by_tick_with_timeouts_crowds_and_damage(kind: str) -> None:
    real, believed = small_graph()
    model = believed if kind == "dp" else real
    rigs = [
        PhysicsRig(e, 12, real, make_teacher(kind, model, 0.3), seed=5, physics=CROWDED)
        for e in ENGINES
    ]
    paths = play(rigs, 100, DAMAGE)
    # the comparison went through every RUNNING path
    assert paths.running > 200 and paths.resumed_failures > 5 and paths.failed_on > 0
    assert rigs[0].world.moves > 30 and rigs[0].world.failures > 10


def test_a_failed_return_drive_fails_on_to_the_explore_branch() -> None:
    real, believed = small_graph(7)
    rigs = [
        PhysicsRig(e, 16, real, make_teacher("dp", believed, 0.5), seed=9, physics=CROWDED)
        for e in ENGINES
    ]
    paths = play(rigs, 160, DAMAGE)
    assert paths.return_to_explore > 0


def _spread(graph: NavGraph, scale: float) -> NavGraph:
    """The same graph with its coordinates ``scale`` times as far apart (corridors to drive)."""
    return NavGraph(
        graph.coords * scale + 20.0,
        graph.indptr,
        graph.indices,
        graph.cost,
        graph.home,
        graph.sites,
    )


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    world=worlds(),
    eps=st.sampled_from([0.0, 0.4, 1.0]),
    seed=st.integers(0, 2**16),
    n=st.integers(1, 6),
    retarget=st.sampled_from([0.0, 0.1, 1.0]),
    rules=st.sampled_from([("random", True), ("first", False), ("first", True), ("random", False)]),
    timeout=st.integers(1, 4),
    collisions=st.booleans(),
)
def test_engines_agree_on_random_physics_worlds(
    world, eps, seed, n, retarget, rules, timeout, collisions
) -> None:
    real, believed = (_spread(g, 40.0) for g in world)
    fallback, loop_guard = rules
    physics = {"substeps": 6, "speed": 30.0, "timeout_ticks": timeout, "collisions": collisions}
    rigs = [
        PhysicsRig(
            e,
            n,
            real,
            make_teacher("dp", believed, eps),
            seed,
            physics=physics,
            retarget_p=retarget,
            fallback=fallback,
            loop_guard=loop_guard,
        )
        for e in ENGINES
    ]
    play(rigs, 30, DAMAGE)


# ------------------------------------------------------------------ whole recorded runs
PHYSICS = {"world": "physics", "episodes": 3, "robots": 7, "ticks": 40, "physics.substeps": 10}
RUNS = {
    "one teacher": ("small", {}, ("dp",), False),
    "three swarms, damage, timeouts": (
        "paper-catastrophic",
        {"nodes": 40, "damage.0.after_episode": 2, "physics.timeout_ticks": 4},
        ("oracle", "dp-red", "dp-black"),
        False,
    ),
    "mixed teachers, noisy channel": (
        "paper-gradual",
        {"nodes": 40, "channel.noise": 0.05, "students.crossover": True},
        ("dp-red", "dp-black", "braggart"),
        True,
    ),
}


def _messages(path: Path) -> list[tuple[str, str, int, bytes]]:
    return list(iter_messages(path))


@pytest.mark.parametrize("case", sorted(RUNS))
def test_a_compiled_physics_run_records_the_batched_runs_messages(tmp_path: Path, case: str):
    name, overrides, teachers, mix = RUNS[case]
    sc = load_scenario(name, {**PHYSICS, **overrides})
    paths = {}
    for engine in ("batched", "compiled"):
        paths[engine] = tmp_path / f"{engine}.mcap"
        run(RunConfig(scenario=sc, teachers=teachers, mix=mix, engine=engine), paths[engine])
    batched, compiled = (_messages(paths[e]) for e in ("batched", "compiled"))
    assert len(batched) > 200
    for k, (b, c) in enumerate(zip(batched, compiled, strict=True)):
        assert b == c, (k, b[:3], c[:3])  # message by message: topic, schema, time, payload
    assert read_run(paths["compiled"]).config["engine"] == "compiled"
    assert "/samples" in read_run(paths["batched"]).topics


@pytest.mark.skipif(not JIT, reason="auto picks the compiled engine only where numba compiles")
def test_auto_picks_the_compiled_engine_in_the_physics_world() -> None:
    from edlc.experiment.parts import build_parts
    from edlc.sim.rescue.compiled_physics import CompiledPhysicsRescue

    sc = load_scenario("small", {"robots": 3, "world": "physics"})
    ticker = build_parts(RunConfig(scenario=sc)).swarms[0].ticker
    assert isinstance(ticker, CompiledPhysicsRescue) and ticker.mode == "compiled"
    traced = build_parts(RunConfig(scenario=sc, trace_xbt=True)).swarms[0].ticker
    assert traced.mode == "reference"  # (a trace: the XBT engines)
