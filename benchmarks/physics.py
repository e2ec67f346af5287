"""Benchmark of the pymunk physics world: body-steps per second of bulk steering + stepping.

The paper-static graph (200 nodes in 500 x 500) with N robots (50, 500, 2000) that all drive all
the time: every tick each robot's ``go`` is called (a new random out-edge when the last move ended),
then ``PhysicsWorld.after_tick`` runs ``substeps`` physics steps (default 60) with the velocities of
all driving bodies set in bulk (``pymunk.batch`` + numpy). Robots start on random nodes (as in the
middle of a run). Timed: ``after_tick`` alone (steering + ``space.step`` + arrival checks) and the
whole tick (with the ``go`` calls). Collisions on, default radius 2.5.

Also: the same world with every robot starting in one crowd at home (the first ticks of a run);
there the contact solver (``space.step``), not the steering, sets the pace.

For comparison the same pure-pursuit steering written as a per-body Python loop (``body.position``
read, ``body.velocity`` set per body per step) over the same space, for a few ticks.

Last, whole ``paper-static`` runs (oracle teacher, no recording) in the physics world with each
engine (``compiled``, ``batched``, ``reference``): the CPU seconds spent in the XBT tick (the
engine's decisions and the ``go`` leaves) and in the physics (``after_tick``), and the whole run;
every engine gives the same run (checked: the episode rewards agree).

Usage: ``.venv/bin/python benchmarks/physics.py [--quick] [--engines-only]``; the last line is JSON.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from edlc.sim.rescue import RescueSwarm
from edlc.sim.scenario import load_scenario
from edlc.sim.worlds.graph import GraphWorld
from edlc.sim.worlds.physics import PhysicsTerrain
from edlc.xbt.nodes import Status


def _setup(
    n: int, radius: float, spread: bool = True
) -> tuple[object, RescueSwarm, GraphWorld, np.random.Generator]:
    sc = load_scenario(
        "paper-static", {"world": "physics", "robots": n, "physics.robot_radius": radius}
    )
    seeds = np.random.SeedSequence(sc.seed).spawn(8)
    graph_world = GraphWorld(sc.generate_graph(np.random.default_rng(seeds[0])))
    world = PhysicsTerrain(graph_world, sc).for_swarm(n)
    swarm = RescueSwarm(world, n, None, np.random.default_rng(1))
    rng = np.random.default_rng(2)
    if spread:  # robots on random nodes, as mid-run (else all in one crowd at home)
        world.place(swarm, rng.integers(0, graph_world.graph.n_nodes, n))
    return world, swarm, graph_world, rng


def _random_edges(graph: object, node: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    start, deg = graph.indptr[node], np.diff(graph.indptr)[node]  # type: ignore[attr-defined]
    return graph.indices[start + (rng.random(node.size) * deg).astype(np.int64)]  # type: ignore[attr-defined]


def _tick(
    world: object,
    swarm: RescueSwarm,
    graph: object,
    rng: np.random.Generator,
    dst: np.ndarray,
    t: int,
) -> float:
    """One tick: go for every robot (new random edge where the last move ended), then physics."""
    swarm.tick = t
    swarm.events.clear()
    agents = np.arange(swarm.n_robots)
    status, _ = world.go(swarm, agents, dst)  # type: ignore[attr-defined]
    again = np.flatnonzero(status != Status.RUNNING)
    if again.size:
        dst[again] = _random_edges(graph, swarm.arrays.node[again], rng)
        world.go(swarm, again, dst[again])  # type: ignore[attr-defined]
    swarm.samples.count[:] = 0  # nobody hands samples in here
    t0 = time.perf_counter()
    world.after_tick(swarm)  # type: ignore[attr-defined]
    return time.perf_counter() - t0


def bulk(n: int, ticks: int, radius: float = 2.5, spread: bool = True) -> dict[str, float]:
    """Body-steps/s of the world's bulk steering over ``ticks`` ticks of ``n`` robots."""
    world, swarm, gw, rng = _setup(n, radius, spread)
    graph = gw.graph
    dst = _random_edges(graph, swarm.arrays.node, rng)
    for t in range(3):  # warm up, get everybody moving
        _tick(world, swarm, graph, rng, dst, t)
    physics = 0.0
    t0 = time.perf_counter()
    for t in range(3, 3 + ticks):
        physics += _tick(world, swarm, graph, rng, dst, t)
    total = time.perf_counter() - t0
    steps = world.params.substeps * ticks  # type: ignore[attr-defined]
    return {
        "robots": n,
        "body_steps_per_s": round(n * steps / physics),
        "body_steps_per_s_with_go": round(n * steps / total),
        "ms_per_tick": round(total / ticks * 1e3, 3),
        "moves": world.moves,  # type: ignore[attr-defined]
        "failures": world.failures,  # type: ignore[attr-defined]
    }


def per_body_loop(n: int, ticks: int, radius: float = 2.5) -> dict[str, float]:
    """The same steering as a per-body Python loop (the baseline bulk steering replaces)."""
    world, swarm, gw, rng = _setup(n, radius)
    graph, p = gw.graph, world.params  # type: ignore[attr-defined]
    dst = _random_edges(graph, swarm.arrays.node, rng)
    _tick(world, swarm, graph, rng, dst, 0)  # start drives
    space, bodies = world.bodies.space, world.bodies._bodies  # type: ignore[attr-defined]
    lane = [(z.real, z.imag) for z in world._lane]  # type: ignore[attr-defined]
    u = [(z.real, z.imag) for z in world._dir]  # type: ignore[attr-defined]
    length = world._len.tolist()  # type: ignore[attr-defined]
    vmax, dt, look = p.velocity, p.dt, 2.0 * p.corridor_width
    t0 = time.perf_counter()
    for _ in range(ticks * p.substeps):
        for i, body in enumerate(bodies):
            x, y = body.position
            ax, ay = lane[i]
            ux, uy = u[i]
            s = min(max((x - ax) * ux + (y - ay) * uy + look, 0.0), length[i])
            dx, dy = ax + ux * s - x, ay + uy * s - y
            d = math.hypot(dx, dy)
            k = min(vmax / max(d, 1e-12), 1.0 / dt)
            body.velocity = (dx * k, dy * k)
        space.step(dt)
    elapsed = time.perf_counter() - t0
    return {"robots": n, "body_steps_per_s": round(n * ticks * p.substeps / elapsed)}


def engines(n: int, episodes: int, ticks: int) -> list[dict[str, float | str]]:
    """CPU seconds of whole physics runs per engine: XBT tick, physics, total (no recording).

    CPU time of this process (``time.process_time``), not wall time: the machine is shared.
    """
    from edlc.experiment import RunConfig
    from edlc.experiment.loop import Simulation

    sc = load_scenario(
        "paper-static", {"world": "physics", "robots": n, "episodes": episodes, "ticks": ticks}
    )
    out: list[dict[str, float | str]] = []
    rewards = []
    for engine in ("compiled", "batched", "reference"):
        sim = Simulation(RunConfig(scenario=sc, teachers=("oracle",), engine=engine))
        swarm, spent = sim.swarms[0], {"xbt": 0.0, "physics": 0.0}
        if engine == "compiled":  # compile (or load the cache) outside the timing
            _warm_up()

        ticker, world = swarm.ticker, swarm.world
        ticker.tick = _timed(ticker.tick, spent, "xbt")  # type: ignore[method-assign]
        world.after_tick = _timed(world.after_tick, spent, "physics")  # type: ignore[method-assign]
        t0 = time.process_time()
        sim.play(None, None)
        total = time.process_time() - t0
        rewards.append([e.reward for e in sim.episodes])
        out.append(
            {
                "engine": engine,
                "robots": n,
                "ticks": episodes * ticks,
                "xbt_s": round(spent["xbt"], 3),
                "physics_s": round(spent["physics"], 3),
                "total_s": round(total, 3),
            }
        )
    assert all(r == rewards[0] for r in rewards), "the engines disagree"
    return out


def _timed(fn: Callable[..., Any], spent: dict[str, float], key: str) -> Callable[..., Any]:
    """``fn``, adding the CPU seconds of each call to ``spent[key]``."""

    def call(*args: Any) -> Any:
        t0 = time.process_time()
        try:
            return fn(*args)
        finally:
            spent[key] += time.process_time() - t0

    return call


def _warm_up() -> None:
    """One short run with the compiled engine (numba compiles or loads its cache)."""
    from edlc.experiment import RunConfig
    from edlc.experiment.loop import Simulation

    small = load_scenario("small", {"world": "physics", "robots": 2, "episodes": 1, "ticks": 3})
    Simulation(RunConfig(scenario=small, teachers=("oracle",), engine="compiled")).play(None, None)


def main() -> None:
    quick = "--quick" in sys.argv
    sizes = (50, 500) if quick else (50, 500, 2000)
    results: list[dict[str, float]] = []
    for n in sizes if "--engines-only" not in sys.argv else ():
        ticks = max(2, (40 if quick else 200) * 50 // n)
        res = bulk(n, ticks)
        res["per_body_loop_body_steps_per_s"] = per_body_loop(n, max(1, ticks // 4))[
            "body_steps_per_s"
        ]
        crowd = bulk(n, max(1, ticks // 4), spread=False)
        res["home_crowd_body_steps_per_s"] = crowd["body_steps_per_s"]
        results.append(res)
        print(
            f"{n:5d} robots: bulk {res['body_steps_per_s']:>10,} body-steps/s "
            f"(with go calls {res['body_steps_per_s_with_go']:,}), "
            f"per-body loop {res['per_body_loop_body_steps_per_s']:,}, "
            f"all starting in one crowd at home {crowd['body_steps_per_s']:,}; "
            f"{res['ms_per_tick']} ms/tick"
        )
    runs = engines(50, 2 if quick else 10, 250)
    for r in runs:
        print(
            f"paper-static, {r['robots']} robots, {r['ticks']} ticks, {r['engine']:>9}: "
            f"XBT {r['xbt_s']} s, physics {r['physics_s']} s, total {r['total_s']} s"
        )
    print(json.dumps({"benchmark": "physics", "substeps": 60, "results": results, "runs": runs}))


if __name__ == "__main__":
    main()
