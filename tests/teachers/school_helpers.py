"""Shared helpers for the school tests: a real swarm on a hand-made world, driven by hand.

Everything is the real thing (GraphWorld, RescueSwarm, School, the teachers); the tests make the
students' trips themselves: they put the samples of a trip into the swarm's sample buffer, set
what the trip delivered and cost, and call the school hooks in the order the rescue XBT does at
home (``home_visit`` first, then ``drop_off``).
"""

from __future__ import annotations

import numpy as np

from edlc.experiment.config import DEFAULT_DESIGN, decision_node_ids
from edlc.sim.graph import NavGraph
from edlc.sim.rescue import RescueSwarm
from edlc.sim.worlds.graph import GraphWorld
from edlc.teachers.school import School
from edlc.xbt.io import load

DECISIONS = tuple(decision_node_ids(load(DEFAULT_DESIGN)))
GROUP_NODES = (DECISIONS[0], DECISIONS[-1])
PICKUP, DROPOFF = 10.0, 10000.0

# home 0, sites 1 and 2:   2 --15-- 0 --10-- 3 --10-- 4 --10-- 1,  2 --16-- 4 (both directions)
TINY_EDGES = ((0, 3, 10.0), (3, 4, 10.0), (4, 1, 10.0), (0, 2, 15.0), (2, 4, 16.0))
TINY_COORDS = np.array([[0.0, 0.0], [2.0, -2.0], [-1.0, 0.0], [1.0, 0.0], [1.0, -1.0]])


def tiny_graph() -> NavGraph:
    src = [u for u, v, _ in TINY_EDGES] + [v for u, v, _ in TINY_EDGES]
    dst = [v for u, v, _ in TINY_EDGES] + [u for u, v, _ in TINY_EDGES]
    cost = [c for *_, c in TINY_EDGES] * 2
    return NavGraph.from_edges(src, dst, cost, TINY_COORDS, home=0, sites=(1, 2))


def make_swarm(teachers, n_robots: int, seed: int = 0, graph: NavGraph | None = None, **school):
    """A swarm of ``n_robots`` at home with a school of ``teachers`` (School options as kwargs)."""
    graph = graph if graph is not None else tiny_graph()
    world = GraphWorld(graph)
    seeds = np.random.SeedSequence(seed).spawn(2)
    sch = School(
        teachers, n_robots, np.random.default_rng(seeds[0]), group_nodes=GROUP_NODES, **school
    )
    swarm = RescueSwarm(world, n_robots, sch, np.random.default_rng(seeds[1]))
    return swarm, sch


def trip(swarm, robot: int, damage: float, *, tick: int = 0, n_moves: int = 2) -> None:
    """A round trip of ``robot`` along real edges 0 -> 3 -> 0, costing ``damage`` in all.

    The samples belong to the teacher whose decisions the robot follows (group 0 of its plan).
    """
    teacher = int(swarm.arrays.teacher[robot, 0])
    one = np.array([robot])
    for k in range(n_moves):
        src, dst = (0, 3) if k % 2 == 0 else (3, 0)
        swarm.samples.append(
            one,
            tick,
            np.array([src]),
            np.array([dst]),
            np.array([damage / n_moves]),
            False,
            teacher,
        )
    swarm.arrays.delivered[robot] += PICKUP + DROPOFF
    swarm.arrays.damage[robot] += damage


def arrive_home(swarm, sch, robots, tick: int, *, deliver: bool = True) -> None:
    """What the rescue XBT does for robots arriving home: home_visit, then drop_off."""
    robots = np.asarray(robots, dtype=np.int64)
    sch.begin_tick(tick)
    samples, owner = swarm.samples.take(robots)
    sch.visit(robots, samples, owner, swarm.arrays, swarm.world.graph)
    if deliver:
        sch.delivered(robots, swarm.arrays)
