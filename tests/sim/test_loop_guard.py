"""The loop guard (edlc.sim.rescue ``_guarded_hop``): a planned hop back into a recent node.

``SwarmArrays.recent`` holds the nodes a robot left since its target last changed; a plan whose
next hop leads into one of them is a loop in the robot's copy of the table (noise, stale tables):
the robot distrusts the entry and takes a uniformly random real edge. A consistent table never
loops (the round trip at a target is no loop), so there the guard never fires.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rescue_rig import ENGINES, Rig, binomial_band, make_teacher, worlds

from edlc.codes import RewardKind
from edlc.experiment import RunConfig
from edlc.experiment.loop import Simulation
from edlc.sim.scenario import load_scenario

engines = pytest.mark.parametrize("engine", ENGINES)
SITE_1 = 1  # target index of site 1 (targets: home 0, site 1, site 2)


def two_cycle_rig(engine: str, n: int, **options) -> Rig:
    """Robots at node 3 toward site 1 holding the oracle's table with 4 -> 3 (not 4 -> 1).

    Toward site 1 the table now says 3 -> 4 and 4 -> 3: followed blindly, a 2-cycle forever.
    """
    rig = Rig(engine, n, retarget_p=0.0, explore=False, **options)
    rig.begin_episode()
    plan = rig.school.book.plans[rig.school.current[0]]
    table = plan.next_hop.copy()
    assert table[SITE_1, 3] == 4 and table[SITE_1, 4] == 1
    table[SITE_1, 4] = 3
    slot = rig.school.book.add(plan.replace(next_hop=table))
    rig.arrays.plan[:] = slot
    rig.arrays.teacher[:] = 0
    rig.place(3, target=SITE_1, carrying=False)
    return rig


def loops(rig: Rig) -> np.ndarray:
    return rig.swarm._guarded_hop(np.arange(rig.swarm.n_robots))[1]


@engines
def test_a_two_cycle_in_the_table_is_broken_with_a_random_real_edge(engine: str) -> None:
    n = 90
    rig = two_cycle_rig(engine, n)
    assert not loops(rig).any()
    rig.step()  # 3 -> 4 as planned; the robots remember 3
    assert (rig.arrays.node == 4).all()
    assert ((rig.arrays.recent == 3).sum(axis=1) == 1).all()
    assert loops(rig).all()  # the table's 4 -> 3 goes back: distrusted
    step = rig.step()
    assert not (step.kind == RewardKind.FAILURE).any()
    # no planned hop: the real edges of 4 in table order [1, 2, 3], the first swapped with a
    # uniformly random one (explore_pick), although exploration is off
    u = rig.swarm.random.explore_pick
    expected = np.array([1, 2, 3])[np.minimum((u * 3).astype(int), 2)]
    assert rig.arrays.node.tolist() == expected.tolist()
    for v in (1, 2, 3):
        lo, hi = binomial_band(n, 1 / 3)
        assert lo <= int((rig.arrays.node == v).sum()) <= hi
    # whoever went back to 3 distrusts 3 -> 4 now as well: nobody cycles for long
    left = rig.arrays.node != 3
    for _ in range(14):
        rig.step()
        left |= ~np.isin(rig.arrays.node, [3, 4])
    assert left.all()


@engines
def test_without_the_memory_the_two_cycle_is_a_trap(engine: str) -> None:
    """The control: forgetting the recent nodes each tick, robots follow the cycle forever."""
    rig = two_cycle_rig(engine, 20)
    for k in range(12):
        rig.arrays.recent[:] = -1
        rig.step()
        assert (rig.arrays.node == (4 if k % 2 == 0 else 3)).all()


@engines
def test_a_new_target_forgets_the_recent_nodes(engine: str) -> None:
    rig = two_cycle_rig(engine, 4)
    rig.step()
    rig.step()  # 3 -> 4 -> (random): two nodes remembered
    assert ((rig.arrays.recent >= 0).sum(axis=1) == 2).all()
    rig.place(4, carrying=True)  # carrying: the robots head home (a new target) ...
    rig.step()
    assert (rig.arrays.target == 0).all()
    recent = np.sort(rig.arrays.recent, axis=1)[:, -1:]
    assert ((rig.arrays.recent >= 0).sum(axis=1) == 1).all() and (recent == 4).all()
    assert (rig.arrays.node == 3).all()  # ... and follow the table: 4 -> 3 -> 0


@engines
def test_the_round_trip_at_a_site_is_not_a_loop(engine: str) -> None:
    # site 2 (neighbours 0 and 4) has its best round trip through home: 2 -> 0 -> 2. A robot that
    # never locates a victim follows it, although each hop leads back to the node it just left.
    rig = Rig(engine, 6, retarget_p=0.0, explore=False, locate_p=0.0)
    rig.begin_episode()
    rig.step()  # at home: a plan
    rig.place(4, target=2, carrying=False)
    rig.arrays.recent[:] = -1
    seen = []
    for _ in range(9):
        assert not loops(rig).any()
        rig.step()
        seen.append(int(rig.arrays.node[0]))
        assert (rig.arrays.node == seen[-1]).all()
    assert seen == [2, 0, 2, 0, 2, 0, 2, 0, 2]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    world=worlds(), engine=st.sampled_from(ENGINES), seed=st.integers(0, 2**16), n=st.integers(1, 5)
)
def test_a_consistent_table_never_triggers_the_guard(world, engine, seed, n) -> None:
    real, _ = world
    rig = Rig(engine, n, graph=real, teacher=make_teacher("oracle", real), seed=seed, explore=False)
    rig.begin_episode()
    for _ in range(40):
        assert not loops(rig).any()
        rig.step()


@pytest.mark.parametrize("world", ["graph", "physics"])
def test_a_whole_oracle_run_never_triggers_the_guard(world: str) -> None:
    sc = load_scenario(
        "small",
        {
            "world": world,
            "episodes": 2,
            "ticks": 60 if world == "graph" else 120,
            "students.explore": False,
            "physics.substeps": 20,
        },
    )
    sim = Simulation(RunConfig(scenario=sc, teachers=("oracle",)))
    swarm = sim.swarms[0].robots
    after = sim.worlds[0].after_tick
    checked = {"ticks": 0, "moves": 0}
    every = np.arange(swarm.n_robots)

    def check(ctx):  # between ticks: the hop the next tick would plan
        after(ctx)
        assert not ctx._guarded_hop(every)[1].any(), ctx.tick
        checked["ticks"] += 1
        checked["moves"] += int((ctx.arrays.recent >= 0).sum())

    sim.worlds[0].after_tick = check
    sim.segments = False  # (a hook between ticks: the run plays tick by tick)
    sim.play(None, None)
    assert checked["ticks"] == sc.episodes * sc.ticks and checked["moves"] > 0


@engines
def test_without_the_guard_the_two_cycle_is_a_trap(engine: str) -> None:
    """``students.loop_guard = false`` (the original code): the mutated table is followed."""
    rig = two_cycle_rig(engine, 20, loop_guard=False)
    for k in range(12):
        rig.step()
        assert (rig.arrays.node == (4 if k % 2 == 0 else 3)).all()
    assert not loops(rig).any()
