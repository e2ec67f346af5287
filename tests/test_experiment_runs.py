"""Whole runs of ``edlc.experiment.run``: determinism, reward bookkeeping, damage, learning."""

from __future__ import annotations

import numpy as np
import pytest

from edlc.experiment import RunConfig, run
from edlc.record import read_run
from edlc.sim.graph import NavGraph
from edlc.sim.scenario import load_scenario

SMALL = {"episodes": 3, "ticks": 40}


def small(**overrides):
    return load_scenario("small", {**SMALL, **overrides})


def test_same_scenario_and_seed_give_the_same_bytes(tmp_path) -> None:
    config = RunConfig(scenario=small())
    first, second = tmp_path / "a.mcap", tmp_path / "b.mcap"
    ra, rb = run(config, first), run(config, second)
    assert ra.path == first and rb.path == second
    assert first.read_bytes() == second.read_bytes()
    assert ra.rewards("dp") == rb.rewards("dp")
    assert not list(tmp_path.glob("*.partial")) and not list(tmp_path.glob("*.lock"))


def test_a_different_seed_gives_different_bytes_and_rewards(tmp_path) -> None:
    a, b = tmp_path / "s0.mcap", tmp_path / "s1.mcap"
    ra = run(RunConfig(scenario=small(seed=0)), a)
    rb = run(RunConfig(scenario=small(seed=1)), b)
    assert a.read_bytes() != b.read_bytes()
    assert ra.rewards("dp") != rb.rewards("dp")


def test_recording_does_not_change_the_run(tmp_path) -> None:
    config = RunConfig(scenario=small())
    recorded, unrecorded = run(config, tmp_path / "r.mcap"), run(config, None)
    assert unrecorded.path is None
    assert recorded.rewards("dp") == unrecorded.rewards("dp")
    assert recorded.ticks == unrecorded.ticks == 3 * 40
    assert recorded.robot_ticks == 3 * 40 * 5


@pytest.mark.parametrize("teachers", [("dp",), ("oracle", "dp")])
def test_episode_rewards_are_the_sums_of_the_reward_events_and_states(tmp_path, teachers) -> None:
    path = tmp_path / "run.mcap"
    result = run(RunConfig(scenario=small(), teachers=teachers), path)
    rec = read_run(path)
    episodes = rec.frame("/episodes")
    events = rec.frame("/rewards")
    states = rec.frame("/swarm/state")
    assert len(episodes) == 3 * len(teachers)
    by_event = events.groupby(["swarm", "episode"])["value"].sum()
    by_state = states.groupby(["swarm", "episode"])["reward"].sum()
    kinds = events.groupby(["swarm", "episode"])["kind"]
    for row in episodes.itertuples():
        key = (row.swarm, row.episode)
        assert row.reward == pytest.approx(by_event[key], rel=1e-12, abs=1e-6)
        assert row.reward == pytest.approx(by_state[key], rel=1e-12, abs=1e-6)
        assert row.reward == pytest.approx(result.episodes[row.episode - 1].reward[row.teacher])
        counts = kinds.get_group(key).value_counts()
        assert row.deliveries == counts.get("dropoff", 0)
        assert row.failures == counts.get("failure", 0)
        assert row.robots == 5
    assert (events["kind"] != "pickup").any() and (events["kind"] == "move").any()
    pickups = events[events["kind"] == "pickup"]["value"]
    dropoffs = events[events["kind"] == "dropoff"]["value"]
    assert (pickups == 10.0).all() and (dropoffs == 10000.0).all()
    assert len(pickups) and len(dropoffs)  # the run is long enough to see both
    assert (events[events["kind"] == "failure"]["value"] == 0.0).all()
    # per robot and tick, too
    per_robot = events.groupby(["swarm", "tick", "robot"])["value"].sum()
    states = states.set_index(["swarm", "tick", "robot"])["reward"]
    assert np.allclose(states.reindex(per_robot.index), per_robot)
    assert (states.drop(per_robot.index) == 0.0).all()


def test_robots_move_along_the_graph_one_edge_per_tick(tmp_path) -> None:
    path = tmp_path / "run.mcap"
    run(RunConfig(scenario=small(robots=7)), path)
    rec = read_run(path)
    edges = rec.frame("/world/graph")
    graph_keys = set(zip(edges["edge_src"], edges["edge_dst"], strict=True))
    nodes = rec.frame("/swarm/state").pivot(index="tick", columns="robot", values="node")
    before, after = nodes.to_numpy()[:-1], nodes.to_numpy()[1:]
    moved = before != after
    assert moved.mean() > 0.5
    crossed = {(int(u), int(v)) for u, v in zip(before[moved], after[moved], strict=True)}
    assert crossed <= graph_keys


def test_catastrophic_damage_is_recorded_at_its_tick(tmp_path) -> None:
    ticks = 40
    sc = load_scenario(
        "paper-catastrophic",
        {"nodes": 30, "robots": 5, "episodes": 3, "ticks": ticks, "damage.0.after_episode": 2},
    )
    event = sc.damage[0]
    path = tmp_path / "cat.mcap"
    run(RunConfig(scenario=sc), path)
    rec = read_run(path)
    graph = rec.frame("/world/graph")
    snapshots = graph.groupby(["tick", "episode", "reason"]).size()
    damage_tick = 2 * ticks  # the first tick of episode 3
    assert list(snapshots.index) == [(0, 1, "initial"), (damage_tick, 3, "damage")]
    nodes = rec.frame("/world/graph", "nodes")

    def as_graph(tick: int) -> NavGraph:
        g, n = graph[graph["tick"] == tick], nodes[nodes["tick"] == tick]
        assert n["node"].tolist() == list(range(sc.nodes))  # same nodes, home and sites
        assert n["home"].tolist() == [True] + [False] * (sc.nodes - 1)
        return NavGraph.from_edges(
            g["edge_src"], g["edge_dst"], g["edge_cost"], n[["x", "y"]].to_numpy()
        )

    before, after = as_graph(0), as_graph(damage_tick)
    removed = len(set(before.keys.tolist()) - set(after.keys.tolist()))
    added = len(set(after.keys.tolist()) - set(before.keys.tolist()))
    # p_delete 0.5 of the undirected pairs: about half the edges go, a few come
    assert 0.25 * before.n_edges < removed < 0.75 * before.n_edges
    assert added > 0
    assert after.is_symmetric() and after.is_strongly_connected()  # reconnect
    kept = np.intersect1d(before.keys, after.keys)
    cost_before = before.cost[np.searchsorted(before.keys, kept)]
    cost_after = after.cost[np.searchsorted(after.keys, kept)]
    assert not np.allclose(cost_before, cost_after)  # cost noise 0.5 on the survivors
    world_events = rec.frame("/world/events")
    assert len(world_events) == 1
    ev = world_events.iloc[0]
    assert (ev["tick"], ev["episode"], ev["kind"]) == (damage_tick, 3, "catastrophic")
    assert (ev["edges_removed"], ev["edges_added"]) == (removed, added)
    assert ev["cost_noise"] == event.cost_noise
    # from the damage tick on, robots move on the new graph
    nodes_by_tick = rec.frame("/swarm/state").pivot(index="tick", columns="robot", values="node")
    late = nodes_by_tick.loc[damage_tick - 1 :].to_numpy()
    src, dst = late[:-1], late[1:]
    moved = src != dst
    assert after.has_edge(src[moved], dst[moved]).all()


def test_the_dp_teacher_learns_and_the_oracle_starts_near_its_plateau() -> None:
    sc = load_scenario("paper-static", {"robots": 20, "episodes": 15, "nodes": 100, "ticks": 150})
    # engine: the batched one is the faster at 20 robots (the results are the same)
    dp = run(RunConfig(scenario=sc, teachers=("dp",), engine="batched"), None).rewards("dp")
    oracle = run(RunConfig(scenario=sc, teachers=("oracle",), engine="batched"), None)
    oracle = oracle.rewards("oracle")
    plateau = float(np.mean(oracle[-5:]))
    assert plateau > 0
    # the oracle knows the world from the start
    assert min(oracle[:2]) > 0.85 * plateau
    # the DP teacher starts far below (an imperfect map, epsilon ~1) and learns
    dp_last = float(np.mean(dp[-3:]))
    assert dp[0] < 0.5 * plateau
    assert dp_last - dp[0] > 0.5 * plateau
    assert dp_last > 0.7 * plateau
