"""The physics world: go semantics, blocking, congestion, bounds and settings (real pymunk)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from edlc.codes import RewardKind
from edlc.errors import EdlcError
from edlc.sim.graph import NavGraph
from edlc.sim.rescue import RescueSwarm
from edlc.sim.scenario import Scenario, ScenarioError, load_scenario
from edlc.sim.scenario.model import validate_data
from edlc.sim.worlds.graph import GraphWorld
from edlc.sim.worlds.physics import PhysicsParams, PhysicsTerrain, PhysicsWorld
from edlc.xbt.nodes import Status

RUN, OK, FAIL = int(Status.RUNNING), int(Status.SUCCEEDED), int(Status.FAILED)


def scenario(**physics) -> Scenario:
    return Scenario.model_validate(
        {"name": "t", "nodes": 3, "graph": {"sites": 1}, "world": "physics", "physics": physics}
    )


def make(graph: NavGraph, n: int, **physics) -> tuple[GraphWorld, PhysicsWorld, RescueSwarm]:
    gw = GraphWorld(graph)
    world = PhysicsTerrain(gw, scenario(**physics)).for_swarm(n)
    swarm = RescueSwarm(world, n, None, np.random.default_rng(0))
    return gw, world, swarm


def line(length: float = 400.0, y: float = 250.0) -> NavGraph:
    """Home 0 and site 1, ``length`` apart, both directions; node 2 off to the side."""
    coords = np.array([[50.0, y], [50.0 + length, y], [50.0, y + 200.0]])
    return NavGraph.from_edges(
        [0, 1, 0, 2], [1, 0, 2, 0], [length, length, 200.0, 200.0], coords, home=0, sites=[1]
    )


def drive(
    world: PhysicsWorld, swarm: RescueSwarm, dst: np.ndarray, start: int = 0, max_ticks: int = 100
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Call go(dst) every tick for unfinished robots; -> (status, reward, ticks) per robot."""
    n = swarm.n_robots
    status = np.full(n, RUN, np.int8)
    reward, ticks = np.zeros(n), np.zeros(n, np.int64)
    for t in range(start, start + max_ticks):
        todo = np.flatnonzero(status == RUN)
        if not todo.size:
            break
        swarm.tick = t
        st_, rw = world.go(swarm, todo, dst[todo])
        status[todo], reward[todo], ticks[todo] = st_, rw, t - start
        world.after_tick(swarm)
    return status, reward, ticks


# ------------------------------------------------------------------------------ settings
def test_defaults_and_derived_values():
    p = PhysicsParams()
    assert (p.dt, p.substeps, p.robot_radius, p.speed) == (1 / 60, 60, 2.5, 50.0)
    assert (p.corridor_width, p.timeout_ticks, p.collisions) == (10.0, 30, True)
    assert p.arrival == 5.0 and p.lane_offset == 2.5
    assert p.velocity == pytest.approx(50.0) and p.step_distance == pytest.approx(50 / 60)


@pytest.mark.parametrize(
    ("physics", "message"),
    [
        ({"speed": -1}, "t: physics.speed: must be > 0"),
        ({"substeps": 0}, "t: physics.substeps: must be >= 1"),
        ({"dt": "fast"}, "t: physics.dt: must be a number"),
        ({"warp": 9}, "t: physics.warp: unknown field"),
        ({"robot_radius": 6}, "t: physics.corridor_width: must be >= 2 * robot_radius (12)"),
        ({"collisions": "maybe"}, "t: physics.collisions: must be true or false"),
    ],
)
def test_bad_settings_are_one_line_scenario_errors(physics, message):
    with pytest.raises(ScenarioError) as info:
        PhysicsParams.parse(physics, "t")
    assert str(info.value) == message
    assert isinstance(info.value, EdlcError)
    for world in ("physics", "graph"):  # the scenario refuses them as it is loaded, any world
        with pytest.raises(ScenarioError) as info:
            data = {"name": "t", "nodes": 3, "graph": {"sites": 1}, "world": world}
            validate_data({**data, "physics": physics}, "t")
        assert str(info.value) == message


def test_dotted_overrides_reach_the_physics_table():
    sc = load_scenario("small", {"world": "physics", "physics.speed": 80.0, "physics.substeps": 7})
    p = PhysicsParams.from_scenario(sc)
    assert sc.world == "physics" and (p.speed, p.substeps) == (80.0, 7)
    assert Scenario.from_toml(sc.to_toml()) == sc


# ------------------------------------------------------------------------------ go semantics
def test_a_move_runs_until_arrival_and_reports_its_time_cost():
    _, world, swarm = make(line(400.0), 1)
    status, reward, ticks = drive(world, swarm, np.array([1]))
    assert status[0] == OK and swarm.arrays.node[0] == 1
    # 400 units at 50 units/tick: ~8 ticks driving, success reported on the tick after arrival
    assert 7 <= ticks[0] <= 9
    cost = -reward[0]
    assert 400 - 5 - 10 <= cost <= 400 + 10  # ~ the edge's length less the arrival radius
    assert abs(swarm.world.pos[0] - (450 + 250j)) <= world.params.arrival
    # the teacher's sample carries that cost; the move reward event too
    assert swarm.samples.count[0] == 1
    assert swarm.samples.cost[0, 0] == cost and not swarm.samples.failed[0, 0]
    assert (swarm.samples.src[0, 0], swarm.samples.dst[0, 0]) == (0, 1)


def test_node_changes_only_on_arrival():
    _, world, swarm = make(line(400.0), 1)
    for t in range(4):
        swarm.tick = t
        status, _ = world.go(swarm, np.array([0]), np.array([1]))
        assert status[0] == RUN and swarm.arrays.node[0] == 0
        world.after_tick(swarm)
        assert swarm.samples.count[0] == 0
    assert 150 < world.pos[0].real < 300  # really on its way


def test_missing_edge_fails_at_once_with_a_failure_sample():
    _, world, swarm = make(line(), 1)
    before = world.pos.copy()
    swarm.tick = 0
    status, reward = world.go(swarm, np.array([0]), np.array([0]))  # no self loop
    assert status[0] == FAIL and reward[0] == 0
    swarm.tick = 0
    status, _ = world.go(swarm, np.array([0]), np.array([5]))  # no such node either
    assert status[0] == FAIL
    assert swarm.samples.count[0] == 2 and swarm.samples.failed[0, :2].all()
    assert np.all(swarm.samples.cost[0, :2] == swarm.failure_penalty)
    world.after_tick(swarm)
    assert np.allclose(world.pos, before) and swarm.arrays.node[0] == 0


def test_a_destroyed_edge_blocks_the_robot_driving_it():
    gw, world, swarm = make(line(400.0), 1)
    goal = 450 + 250j
    for t in range(3):
        swarm.tick = t
        assert world.go(swarm, np.array([0]), np.array([1]))[0][0] == RUN
        world.after_tick(swarm)
    old = gw.graph
    keep = ~((old.src == 0) & (old.dst == 1))
    gw.graph = old.with_edges(old.src[keep], old.dst[keep], old.cost[keep])
    world.graph_changed()
    stuck = world.pos.copy()
    world.after_tick(swarm)  # blocked: it does not go on even before its next go call
    assert world.pos[0] == pytest.approx(stuck[0])
    swarm.tick = 3
    swarm.events.clear()
    status, reward = world.go(swarm, np.array([0]), np.array([1]))
    assert status[0] == FAIL and reward[0] == 0
    assert swarm.samples.failed[0, 0] and swarm.samples.cost[0, 0] == swarm.failure_penalty
    robot, kind, _ = swarm.events.arrays()
    assert robot.tolist() == [0] and kind.tolist() == [RewardKind.FAILURE]
    for t in range(4, 20):  # it keeps trying: it fails every time and never gets there
        swarm.tick = t
        assert world.go(swarm, np.array([0]), np.array([1]))[0][0] == FAIL
        world.after_tick(swarm)
        assert abs(world.pos[0] - goal) > 100 and swarm.arrays.node[0] == 0


def test_damage_before_the_arrival_is_reported_fails_the_move():
    gw, world, swarm = make(line(100.0), 1)
    t = 0
    while not world.arrived[0]:
        swarm.tick = t
        assert world.go(swarm, np.array([0]), np.array([1]))[0][0] == RUN
        world.after_tick(swarm)
        t += 1
    old = gw.graph
    keep = ~((old.src == 0) & (old.dst == 1))
    gw.graph = old.with_edges(old.src[keep], old.dst[keep], old.cost[keep])
    world.graph_changed()
    swarm.tick = t
    assert world.go(swarm, np.array([0]), np.array([1]))[0][0] == FAIL
    assert swarm.arrays.node[0] == 0 and swarm.samples.failed[0, 0]


def test_timeout_fails_the_move():
    _, world, swarm = make(line(400.0), 1, timeout_ticks=3)
    status, reward, ticks = drive(world, swarm, np.array([1]))
    assert status[0] == FAIL and ticks[0] == 3 and reward[0] == 0
    assert swarm.arrays.node[0] == 0 and swarm.samples.failed[0, 0]


def test_an_abandoned_drive_stops():
    _, world, swarm = make(line(400.0), 1)
    swarm.tick = 0
    world.go(swarm, np.array([0]), np.array([1]))
    world.after_tick(swarm)
    here = world.pos.copy()
    swarm.tick = 1  # go is not called again: the XBT left the move
    world.after_tick(swarm)
    assert abs(world.pos[0] - here[0]) < 1.0


def test_oncoming_robots_pass_in_their_lanes():
    _, world, swarm = make(line(400.0), 2)
    world.place(swarm, np.array([0, 1]))
    status, reward, _ = drive(world, swarm, np.array([1, 0]))
    assert status.tolist() == [OK, OK]
    assert np.all(-reward < 400 + 10)  # no detour, no wait: they never met head-on


# ------------------------------------------------------------------------------ congestion
def test_many_robots_through_one_corridor_take_longer_each():
    def mean_cost(n: int, collisions: bool) -> float:
        _, world, swarm = make(line(300.0), n, collisions=collisions, substeps=30)
        status, reward, _ = drive(world, swarm, np.ones(n, np.int64))
        assert np.all(status == OK)
        return float(-reward.mean())

    alone = mean_cost(1, True)
    assert mean_cost(1, False) == alone
    crowd = mean_cost(40, True)
    ghosts = mean_cost(40, False)  # the same start, no contacts
    assert crowd > 1.05 * alone
    assert crowd > 1.03 * ghosts
    assert ghosts < 1.05 * alone  # what is left without contacts: the spread of the start


# ------------------------------------------------------------------------------ bounds
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**16), n=st.integers(1, 40))
def test_robots_stay_inside_the_walls(seed, n):
    rng = np.random.default_rng(seed)
    sc = load_scenario("small", {"seed": seed, "world": "physics", "physics.substeps": 10})
    gw = GraphWorld(sc.generate_graph(rng))
    terrain = PhysicsTerrain(gw, sc)
    world = terrain.for_swarm(n)
    swarm = RescueSwarm(world, n, None, rng)
    g = gw.graph
    lo, hi = terrain.bounds
    dst = np.zeros(n, np.int64)
    for t in range(12):
        swarm.tick = t
        node = swarm.arrays.node
        deg = np.diff(g.indptr)[node]
        fresh = ~world.active
        pick = g.indptr[node] + (rng.random(n) * deg).astype(np.int64)
        dst = np.where(fresh & (deg > 0), g.indices[np.minimum(pick, g.n_edges - 1)], dst)
        world.go(swarm, np.arange(n), dst)
        world.after_tick(swarm)
        x, y, heading = world.positions(swarm)
        assert np.all((x >= lo) & (x <= hi) & (y >= lo) & (y <= hi))
        assert np.all(np.isfinite(heading))
    world.bodies.check_order()  # the batch rows still map to the same bodies
