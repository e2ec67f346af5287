"""Differential: without congestion the physics world visits the graph world's nodes, in order.

Same scenario, seed and teacher in both worlds; every random draw that could depend on timing is
made irrelevant (one victim site, ``locate_p = 1``, ``retarget_p = 0``, no exploration, one
episode so the teacher never updates, and a teacher map with the true edges so every planned hop
exists and the table is consistent: no failure fallback, no loop guard). Then each robot's plan
does not depend on how long a move takes: the sequence of nodes each robot visits, and the samples
it reports, must be the same in both worlds (ignoring timing).

A planned hop that does not exist is different: after its failure the robot takes a uniformly
random real edge, drawn from the tick's ``explore_pick`` row, and a move takes one tick in the
graph world but several in the physics world, so the two draw at different ticks and part ways
there. With a badly wrong map both worlds still agree up to and including the first failure, then
both fall back to a real edge, and every failure either reports is a phantom hop of the same table.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from edlc.experiment import RunConfig
from edlc.experiment.loop import Simulation
from edlc.sim.scenario import load_scenario

EXACT_MAP = {"teacher_map.missing": 0.0, "teacher_map.extra": 0.0}
BAD_MAP = {"teacher_map.missing": 0.3, "teacher_map.extra": 0.3}


def _visits(world: str, seed: int, teacher: str, robots: int, ticks: int, **over):
    sc = load_scenario(
        "small",
        {
            "world": world,
            "seed": seed,
            "robots": robots,
            "episodes": 1,
            "ticks": ticks,
            "graph.sites": 1,
            "victims.locate_p": 1.0,
            "victims.retarget_p": 0.0,
            "students.explore": False,
            "physics.collisions": False,
            "physics.substeps": 20,
            **EXACT_MAP,
            **over,
        },
    )
    # the batched leaves: this test watches their sample buffer calls (the compiled kernel writes
    # the buffer directly; it records the same messages, see test_rescue_engines.py)
    sim = Simulation(RunConfig(scenario=sc, teachers=(teacher,), engine="batched"))
    swarm = sim.swarms[0].robots
    nodes: list[list[int]] = [[int(swarm.world.graph.home)] for _ in range(robots)]
    samples: list[list[tuple[int, int, bool]]] = [[] for _ in range(robots)]
    world = sim.worlds[0]
    after = world.after_tick

    def record(robots_ctx):
        after(robots_ctx)
        for r, v in enumerate(robots_ctx.arrays.node.tolist()):
            if v != nodes[r][-1]:
                nodes[r].append(v)

    world.after_tick = record
    buffer = swarm.samples
    append = buffer.append

    def log(robots_, tick, src, dst, cost, failed, teacher=-1):  # every sample, as it is taken
        rows = np.broadcast_arrays(robots_, src, dst, failed)
        for r, s, d, f in zip(*(a.tolist() for a in rows), strict=True):
            samples[r].append((s, d, bool(f)))
        append(robots_, tick, src, dst, cost, failed, teacher)

    append_one = buffer.append_one

    def log_one(robot, tick, src, dst, cost, failed, teacher):  # the reference leaves' form
        samples[robot].append((src, dst, bool(failed)))
        append_one(robot, tick, src, dst, cost, failed, teacher)

    buffer.append = log
    buffer.append_one = log_one
    sim.play(None, None)
    return nodes, samples, sim


def _same_prefix(a: list, b: list, at_least: int) -> None:
    n = min(len(a), len(b))
    assert n >= at_least, (len(a), len(b))
    assert a[:n] == b[:n]


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    teacher=st.sampled_from(["oracle", "dp"]),
    robots=st.sampled_from([1, 3]),
)
def test_physics_visits_the_graph_worlds_nodes(seed, teacher, robots):
    g_nodes, g_samples, _ = _visits("graph", seed, teacher, robots, 60)
    p_nodes, p_samples, sim = _visits("physics", seed, teacher, robots, 300)
    assert sim.worlds[0].moves >= 10 * robots  # the physics robots really drove
    assert sim.worlds[0].failures == 0
    for r in range(robots):
        _same_prefix(g_nodes[r], p_nodes[r], 8)
        n = min(len(g_samples[r]), len(p_samples[r]))
        assert g_samples[r][:n] == p_samples[r][:n]
        assert not any(f for *_, f in g_samples[r] + p_samples[r])
        assert len(g_samples[r]) == len(g_nodes[r]) - 1  # a sample per move: none missed
        assert len(p_samples[r]) == len(p_nodes[r]) - 1


def _phantom_hops(sim) -> set[tuple[int, int]]:
    """The ``(node, hop)`` entries of the tables the robots hold that are no real edge."""
    swarm = sim.swarms[0]
    graph, book = sim.world.graph, swarm.school.book
    held = {int(s) for s in swarm.robots.arrays.plan.reshape(-1).tolist() if s >= 0}
    return {
        (u, v)
        for slot in held
        for row in book.plans[slot].next_hop.tolist()
        for u, v in enumerate(row)
        if v >= 0 and not graph.has_edge(u, v)
    }


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), robots=st.sampled_from([1, 3]))
@example(seed=0, robots=3)  # (~30 failures per robot in each world; some seeds have none)
def test_both_worlds_handle_a_missing_hop_alike(seed, robots):
    g_nodes, g_samples, g_sim = _visits("graph", seed, "dp", robots, 60, **BAD_MAP)
    p_nodes, p_samples, p_sim = _visits("physics", seed, "dp", robots, 300, **BAD_MAP)
    phantoms = _phantom_hops(g_sim)
    assert phantoms == _phantom_hops(p_sim) and phantoms  # the same (badly wrong) table
    graph = g_sim.world.graph
    for r in range(robots):
        g, p = g_samples[r], p_samples[r]
        first = next((i for i, (*_, f) in enumerate(g) if f), None)
        if first is None or first >= len(p):  # no failure yet: exactly as above
            n = min(len(g), len(p))
            assert g[:n] == p[:n]
            assert g_nodes[r][: n + 1] == p_nodes[r][: n + 1]
            continue
        # the same moves up to and including the first failure (no draw was used before it) ...
        assert g[: first + 1] == p[: first + 1]
        assert g_nodes[r][: first + 1] == p_nodes[r][: first + 1]
        src = g[first][0]
        for samples in (g, p):
            # ... then, in both, a real edge out of the same node (the random fallback)
            if first + 1 < len(samples):
                s, d, failed = samples[first + 1]
                assert s == src and not failed and graph.has_edge(s, d)
    for samples in (*g_samples, *p_samples):
        for k, (s, d, failed) in enumerate(samples):
            if failed:  # every failure is a phantom hop of the table, never a real edge ...
                assert (s, d) in phantoms
                if k + 1 < len(samples):  # ... and the robot goes on along a real edge from there
                    s2, d2, failed2 = samples[k + 1]
                    assert s2 == s and not failed2 and graph.has_edge(s2, d2)
            else:
                assert graph.has_edge(s, d)


def test_a_move_takes_several_ticks_in_physics():
    g_nodes, _, _ = _visits("graph", 3, "oracle", 1, 100)
    p_nodes, _, _ = _visits("physics", 3, "oracle", 1, 100)
    _same_prefix(g_nodes[0], p_nodes[0], 5)
    assert len(p_nodes[0]) * 2 < len(g_nodes[0])  # fewer moves in the same number of ticks
