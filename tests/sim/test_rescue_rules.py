"""The rescue robot rules (edlc.sim.rescue docstring), tick by tick through the bundled XBT.

A 5-node hand-made world (home 0, sites 1 and 2, see ``rescue_rig``), a real School and a real
teacher; every rule is checked with the batched evaluator and the reference interpreter.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rescue_rig import (
    ENGINES,
    TINY_COORDS,
    TINY_EDGES,
    Rig,
    binomial_band,
    make_teacher,
    symmetric_graph,
    tiny_graph,
    tunnel_map,
    worlds,
)

from edlc.codes import Activity, RewardKind
from edlc.sim.graph import NavGraph
from edlc.teachers.school import MessageKind
from edlc.xbt.nodes import Status

MOVE, PICKUP, DROPOFF, FAILURE = (
    RewardKind.MOVE,
    RewardKind.PICKUP,
    RewardKind.DROPOFF,
    RewardKind.FAILURE,
)
engines = pytest.mark.parametrize("engine", ENGINES)


@engines
def test_first_tick_takes_the_plan_at_home_and_moves_one_edge(engine: str) -> None:
    rig = Rig(engine, 4, retarget_p=0.0)
    step = rig.start()
    a = rig.arrays
    assert (a.teacher == 0).all() and (a.plan == rig.school.current[0]).all()
    assert set(a.target.tolist()) <= {1, 2}
    # oracle plan from home: site 1 via 3, site 2 directly
    expected = np.where(a.target == 1, 3, 2)
    assert a.node.tolist() == expected.tolist()
    assert step.reward.tolist() == [-10.0 if t == 1 else -15.0 for t in a.target.tolist()]
    assert (a.activity == Activity.EXPLORE).all()
    log = rig.school.messages
    assert [k for k in log.kind if k != MessageKind.REPORT].count(MessageKind.PLAN) == 4


@engines
def test_locate_frequency_is_locate_p_at_sites_only(engine: str) -> None:
    n, ticks = 50, 40
    rig = Rig(engine, n)
    rig.start()
    located = 0
    for _ in range(ticks):
        rig.place(1, target=1, carrying=False)
        step = rig.step()
        draws = rig.swarm.random.locate  # this tick's draws (made at begin_tick)
        picked = np.zeros(n, bool)
        picked[step.robot[step.kind == PICKUP]] = True
        # exactly the robots whose locate draw is below locate_p (0.3) picked up a victim ...
        assert picked.tolist() == (draws < 0.3).tolist()
        located += int(picked.sum())
        a = rig.arrays
        # ... they stayed at the site with +10 (no move in that tick), the others moved on
        assert (a.carrying == picked).all()
        assert (a.node[picked] == 1).all() and (a.node[~picked] == 4).all()
        assert step.reward[picked].tolist() == [10.0] * int(picked.sum())
        assert (step.reward[~picked] == -10.0).all()
        assert (a.activity[picked] == Activity.RESCUE).all()
        for r in np.flatnonzero(picked)[:3]:
            assert step.events_of(int(r)) == [(PICKUP, 10.0)]
    lo, hi = binomial_band(n * ticks, 0.3)
    assert lo <= located <= hi
    # nowhere else: robots at node 3 (not a site) never locate a victim
    for _ in range(5):
        rig.place(3, target=1, carrying=False)
        step = rig.step()
        assert not (step.kind == PICKUP).any() and not rig.arrays.carrying.any()


@engines
def test_a_carrying_robot_at_a_site_does_not_pick_up_again_and_heads_home(engine: str) -> None:
    rig = Rig(engine, 30)
    rig.start()
    rig.place(1, target=1, carrying=True)
    step = rig.step()
    locates = rig.swarm.random.locate < 0.3
    assert locates.any()  # some of them "locate" a victim: the draw is made anyway
    assert not (step.kind == PICKUP).any()
    a = rig.arrays
    assert a.carrying.all() and (a.target == 0).all() and (a.node == 4).all()
    assert (a.activity == Activity.RETURN).all() and (step.reward == -10.0).all()


@engines
def test_carry_home_and_drop_off_for_ten_thousand(engine: str) -> None:
    rig = Rig(engine, 3)
    rig.start()
    rig.place(1, target=1, carrying=True)
    path = []
    for _ in range(3):  # 1 -> 4 -> 3 -> 0 on the oracle's way home
        step = rig.step()
        path.append(rig.arrays.node.tolist())
        assert (step.reward == -10.0).all() and rig.arrays.carrying.all()
    assert path == [[4] * 3, [3] * 3, [0] * 3]
    step = rig.step()
    a = rig.arrays
    assert (a.node == 0).all() and not a.carrying.any()  # no move in the drop-off tick
    assert step.reward.tolist() == [10000.0] * 3
    assert (step.status == Status.SUCCEEDED).all()
    for r in range(3):
        assert step.events_of(r) == [(DROPOFF, 10000.0)]
    assert a.reward.tolist() == [10000.0] * 3
    assert (a.activity == Activity.HOME).all()
    step = rig.step()  # and off again
    assert (rig.arrays.node != 0).all() and not (step.kind == DROPOFF).any()


def fallback(rig: Rig, r: int, real: list[int]) -> int:
    """The random real edge robot ``r`` falls back to this tick: ``explore_pick`` picks it."""
    u = float(rig.swarm.random.explore_pick[r])
    return real[min(int(u * len(real)), len(real) - 1)]


@engines
def test_missing_next_hop_gives_a_failure_sample_and_another_real_edge(engine: str) -> None:
    n = 6
    teacher = make_teacher("dp", tunnel_map(), epsilon=0.0)
    rig = Rig(engine, n, teacher=teacher, retarget_p=0.0, explore=False)
    rig.begin_episode()
    rig.place(0, target=1)
    step = rig.step()  # at home: plan; toward site 1 the map says 0 -> 3 -> (tunnel) -> 1
    assert rig.arrays.node.tolist() == [3] * n
    damage_before = rig.arrays.damage.copy()
    step = rig.step()  # the tunnel 3 -> 1 fails; then a uniformly random real edge of [0, 4]
    a = rig.arrays
    # the fallback is forced exploration (explore is off): this tick's explore_pick draw decides
    expected = [fallback(rig, r, [0, 4]) for r in range(n)]
    assert a.node.tolist() == expected
    assert set(expected) == {0, 4}  # (this seed shows both; the rate is checked below)
    assert step.status.tolist() == [Status.SUCCEEDED] * n
    assert step.reward.tolist() == [-10.0] * n  # the failure penalty is not charged
    assert a.reward.tolist() == [-10.0] * n
    assert (a.damage - damage_before).tolist() == [10.0] * n
    for r in range(n):
        assert step.events_of(r) == [(FAILURE, 0.0), (MOVE, -10.0)]
    failed_tick = rig.tick - 1
    assert teacher.n_pending == 0  # nothing reaches the teacher before a home visit

    rig.place(0)  # (the robots that went to 4 are brought home too) ...
    step = rig.step()  # ... home visit: the samples go to the teacher
    handed = rig.school.handed  # one batch per visit call (the reference engine: per robot)
    assert {t for t, _ in handed} == {0}
    rows = sorted(
        row
        for _, s in handed
        for row in zip(
            s.robot.tolist(),
            s.tick.tolist(),
            s.src.tolist(),
            s.dst.tolist(),
            s.cost.tolist(),
            s.failed.tolist(),
            strict=True,
        )
    )
    want = []
    for r in range(n):
        want += [
            (r, failed_tick - 1, 0, 3, 10.0, False),
            (r, failed_tick, 3, 1, 100.0, True),
            (r, failed_tick, 3, expected[r], 10.0, False),
        ]
    assert rows == sorted(want)
    assert teacher.n_pending == 3 * n
    reports = [
        (r, s)
        for k, r, s in zip(
            rig.school.messages.kind,
            rig.school.messages.robot,
            rig.school.messages.samples,
            strict=True,
        )
        if k == MessageKind.REPORT
    ]
    assert reports == [(r, 3) for r in range(n)]

    rig.begin_episode()  # the teacher folds them: the tunnel is gone from its map
    update = teacher.last_update
    assert update.n_failures == n and update.n_deleted_edges == 1
    assert not teacher.model.has_edge(3, 1) and teacher.model.has_edge(1, 3)


@engines
def test_failure_penalty_is_the_configured_one(engine: str) -> None:
    teacher = make_teacher("oracle", tunnel_map())
    rig = Rig(engine, 1, teacher=teacher, retarget_p=0.0, failure_penalty=7.5)
    rig.begin_episode()
    rig.place(3, target=1)
    rig.arrays.plan[:] = rig.school.current[0]
    rig.arrays.teacher[:] = 0
    step = rig.step()
    assert step.events_of(0) == [(FAILURE, 0.0), (MOVE, -10.0)]
    samples = rig.swarm.samples.take(np.array([0]))
    samples = samples[0] if isinstance(samples, tuple) else samples
    assert samples.cost.tolist() == [7.5, 10.0] and samples.failed.tolist() == [True, False]


@engines
def test_a_dead_end_with_only_a_phantom_hop_fails_without_moving(engine: str) -> None:
    # node 5 has no real out-edge (only 4 -> 5); the teacher believes in 5 -> 4
    edges = [(u, v, c) for u, v, c in TINY_EDGES]
    coords = np.vstack([TINY_COORDS, [[3.0, -1.0]]])
    base = symmetric_graph(edges, coords)
    real = NavGraph.from_edges(
        [*base.src, 4], [*base.dst, 5], [*base.cost, 5.0], coords, home=0, sites=(1, 2)
    )
    believed = symmetric_graph([*edges, (4, 5, 5.0)], coords)
    rig = Rig(engine, 2, graph=real, teacher=make_teacher("oracle", believed))
    rig.begin_episode()
    rig.place(5, target=0)
    rig.arrays.plan[:] = rig.school.current[0]
    rig.arrays.teacher[:] = 0
    step = rig.step()
    assert rig.arrays.node.tolist() == [5, 5]
    assert step.status.tolist() == [Status.FAILED] * 2
    assert step.reward.tolist() == [0.0, 0.0]
    for r in range(2):
        assert step.events_of(r) == [(FAILURE, 0.0)]


@engines
def test_exploration_swaps_the_planned_hop_at_the_expected_rate(engine: str) -> None:
    # at node 4 toward site 1 the plan says 1; real candidates [1, 2, 3]. Exploration (p = eps)
    # swaps the first candidate with a uniformly random real one, itself included.
    n, ticks = 60, 40
    rig = Rig(engine, n, teacher=make_teacher("dp", tiny_graph(), epsilon=0.7), retarget_p=0.0)
    rig.start()
    eps = rig.teacher.epsilon  # what the students read (0.7 ** 2 after an episode w/o samples)
    assert rig.school.epsilon_of(np.array([0]))[0] == eps and 0.4 < eps < 0.6
    counts = {1: 0, 2: 0, 3: 0}
    for _ in range(ticks):
        rig.place(4, target=1, carrying=False)
        step = rig.step()
        assert not (step.kind == FAILURE).any()
        for v, c in zip(*np.unique(rig.arrays.node, return_counts=True), strict=True):
            counts[int(v)] += int(c)
    trials = n * ticks
    off_plan = counts[2] + counts[3]
    lo, hi = binomial_band(trials, eps * 2 / 3)
    assert lo <= off_plan <= hi
    lo, hi = binomial_band(off_plan, 0.5)
    assert lo <= counts[2] <= hi


@engines
@pytest.mark.parametrize("explore", [True, False])
def test_exploration_never_puts_a_phantom_hop_behind_a_real_one(engine: str, explore: bool) -> None:
    # at node 3 toward site 1 the map's hop is the tunnel: it is tried (and fails) first every
    # time; then the robot takes a uniformly random real edge of [0, 4] - the exploration swap is
    # forced, so the rate is 1/2 whatever the teacher's epsilon (0.8) and with exploration off
    n, ticks = 50, 30
    teacher = make_teacher("dp", tunnel_map(), epsilon=0.8)
    rig = Rig(engine, n, teacher=teacher, retarget_p=0.0, explore=explore)
    rig.start()
    assert teacher.epsilon > 0.5
    to_four = 0
    for _ in range(ticks):
        rig.place(3, target=1, carrying=False)
        step = rig.step()
        for r in range(n):
            events = step.events_of(r)
            assert events[0] == (FAILURE, 0.0) and [k for k, _ in events] == [FAILURE, MOVE]
        assert rig.arrays.node.tolist() == [fallback(rig, r, [0, 4]) for r in range(n)]
        to_four += int((rig.arrays.node == 4).sum())
    lo, hi = binomial_band(n * ticks, 0.5)
    assert lo <= to_four <= hi


@engines
def test_without_exploration_the_plan_is_followed(engine: str) -> None:
    rig = Rig(
        engine,
        20,
        teacher=make_teacher("dp", tiny_graph(), epsilon=0.9),
        retarget_p=0.0,
        explore=False,
    )
    rig.start()
    for _ in range(5):
        rig.place(4, target=1, carrying=False)
        rig.step()
        assert (rig.arrays.node == 1).all()


@engines
def test_retarget_picks_sites_uniformly(engine: str) -> None:
    n, ticks = 40, 30
    rig = Rig(engine, n, retarget_p=1.0)
    rig.start()
    hits = 0
    for _ in range(ticks):
        rig.place(3, carrying=False)
        rig.step()
        assert set(rig.arrays.target.tolist()) <= {1, 2}
        hits += int((rig.arrays.target == 1).sum())
    lo, hi = binomial_band(n * ticks, 0.5)
    assert lo <= hits <= hi


# ------------------------------------------------------------------ properties on random worlds
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    world=worlds(),
    engine=st.sampled_from(ENGINES),
    eps=st.sampled_from([0.0, 0.3, 1.0]),
    seed=st.integers(0, 2**16),
    n=st.integers(1, 5),
)
def test_one_real_edge_per_tick_and_rewards_add_up(world, engine, eps, seed, n) -> None:
    real, believed = world
    rig = Rig(engine, n, graph=real, teacher=make_teacher("dp", believed, epsilon=eps), seed=seed)
    rig.begin_episode()
    for _ in range(25):
        step = rig.step()
        after = rig.arrays.node
        moved = after != step.before
        # a robot's node changes at most along one real edge per tick
        assert real.has_edge(step.before[moved], after[moved]).all()
        per_robot_moves = np.bincount(step.robot[step.kind == MOVE], minlength=n)
        assert (per_robot_moves == moved).all()
        # reward events, the tick's reward array and the ticker's reward agree
        event_sum = np.bincount(step.robot, weights=step.value, minlength=n)
        assert np.allclose(event_sum, rig.arrays.reward)
        assert np.allclose(step.reward, rig.arrays.reward)
        costs = real.edge_cost(step.before[moved], after[moved])
        assert np.allclose(step.reward[moved], -costs)
        assert set(step.reward[~moved].tolist()) <= {0.0, 10.0, 10000.0}
        # this tick's samples: real edges at their cost, failures exactly for phantom hops
        buf = rig.swarm.samples
        mine = (np.arange(buf.capacity)[None, :] < buf.count[:, None]) & (buf.tick == rig.tick - 1)
        src, dst, cost, failed = buf.src[mine], buf.dst[mine], buf.cost[mine], buf.failed[mine]
        assert not real.has_edge(src[failed], dst[failed]).any()
        assert np.allclose(cost[failed], rig.swarm.failure_penalty)
        assert np.allclose(real.edge_cost(src[~failed], dst[~failed]), cost[~failed])
        assert int((~failed).sum()) == int(moved.sum())
        assert int(failed.sum()) == int((step.kind == FAILURE).sum())


@engines
def test_first_fallback_takes_the_first_real_edge_in_table_order(engine: str) -> None:
    """``students.fallback = "first"`` (the original code): after the failure, table order."""
    n = 6
    teacher = make_teacher("dp", tunnel_map(), epsilon=0.0)
    rig = Rig(engine, n, teacher=teacher, retarget_p=0.0, explore=False, fallback="first")
    rig.begin_episode()
    rig.place(0, target=1)
    rig.step()
    assert rig.arrays.node.tolist() == [3] * n
    step = rig.step()  # the tunnel 3 -> 1 fails; the first real out-edge of 3 in table order
    first = int(rig.world.graph.indices[rig.world.graph.indptr[3]])
    assert rig.arrays.node.tolist() == [first] * n
    for r in range(n):
        assert step.events_of(r)[0] == (FAILURE, 0.0)
