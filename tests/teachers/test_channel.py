"""The teacher/student channel: noise (mutation) and bandwidth (seed §III.C).

Unit level (Channel.transmit on a generated 30-node world), through the school (what a student
holds after taking a plan), in recorded runs (the /messages counts), and the seed's claim that
noise is mutation: without deliberate exploration a noisy channel still makes the swarm explore.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from school_helpers import DECISIONS, arrive_home, make_swarm, tiny_graph

from edlc.experiment import RunConfig, run
from edlc.record import read_run
from edlc.sim.scenario import load_scenario
from edlc.teachers.channel import Channel
from edlc.teachers.oracle import OracleTeacher
from edlc.teachers.plan import compute_plan


@pytest.fixture(scope="module")
def world():
    g = load_scenario("small").generate_graph(np.random.default_rng(4))
    assert g.n_nodes == 30 and (g.out_degree() > 0).all()
    return g


def real_next_hops(world) -> np.ndarray:
    return compute_plan(world, teacher="t").next_hop


def band(p: float, n: int, z: float = 4.5) -> float:
    return z * np.sqrt(p * (1 - p) / n)


@pytest.mark.parametrize("p", [0.02, 0.05, 0.3])
def test_corruption_rate_matches_p_and_corrupted_entries_are_real_out_neighbours(world, p):
    rng = np.random.default_rng(int(p * 1000))
    blank = np.full((3, world.n_nodes), -1, np.int32)  # every hit is visible: -1 -> a neighbour
    hits = total = 0
    for _ in range(300):
        received, corrupted, dropped = Channel(noise=p).transmit(blank, blank, world, rng)
        changed = np.nonzero(received != blank)
        assert corrupted == changed[0].size and dropped == 0
        assert world.has_edge(changed[1], received[changed]).all()
        hits += corrupted
        total += blank.size
    assert abs(hits / total - p) < band(p, total)


def test_corrupted_plan_entries_stay_real_moves(world):
    table = real_next_hops(world)
    rng = np.random.default_rng(1)
    for _ in range(50):
        received, corrupted, _ = Channel(noise=0.2).transmit(table, table, world, rng)
        k, u = np.nonzero(received != table)
        assert k.size <= corrupted  # a corrupted entry may land on the same hop by chance
        assert world.has_edge(u, received[k, u]).all()


@settings(max_examples=50, deadline=None)
@given(rows=st.integers(1, 3), seed=st.integers(0, 2**32 - 1))
def test_without_noise_and_bandwidth_plans_arrive_exactly(world, rows, seed):
    rng = np.random.default_rng(seed)
    table = rng.integers(-1, world.n_nodes, (rows, world.n_nodes)).astype(np.int32)
    previous = rng.integers(-1, world.n_nodes, table.shape).astype(np.int32)
    channel = Channel()
    assert channel.perfect
    received, corrupted, dropped = channel.transmit(table, previous, world, rng)
    assert np.array_equal(received, table) and received is not table
    assert (corrupted, dropped) == (0, 0)


@settings(max_examples=80, deadline=None)
@given(
    rows=st.integers(1, 3),
    bandwidth=st.integers(1, 120),
    noise=st.sampled_from([0.0, 0.1]),
    seed=st.integers(0, 2**32 - 1),
)
def test_bandwidth_delivers_exactly_that_many_entries(world, rows, bandwidth, noise, seed):
    rng = np.random.default_rng(seed)
    table = real_next_hops(world)[:rows]
    previous = rng.integers(-1, world.n_nodes, table.shape).astype(np.int32)
    received, corrupted, dropped = Channel(noise, bandwidth).transmit(table, previous, world, rng)
    arrived = min(bandwidth, table.size)
    flat, sent, held = received.reshape(-1), table.reshape(-1), previous.reshape(-1)
    assert dropped == table.size - arrived
    assert np.array_equal(flat[arrived:], held[arrived:])  # the rest keep the previous values
    if noise == 0.0:
        assert np.array_equal(flat[:arrived], sent[:arrived]) and corrupted == 0
    else:
        assert np.count_nonzero(flat[:arrived] != sent[:arrived]) <= corrupted <= arrived


def test_a_student_keeps_what_it_held_beyond_the_bandwidth():
    g = tiny_graph()
    teacher = OracleTeacher(g, decision_ids=DECISIONS)
    swarm, sch = make_swarm([teacher], 2, channel=Channel(bandwidth=7))
    arrive_home(swarm, sch, np.arange(2), tick=0, deliver=False)
    sent = teacher.plan().next_hop.reshape(-1)
    for r in range(2):
        held = sch.book.tables[swarm.arrays.plan[r, 0]].reshape(-1)
        assert np.array_equal(held[:7], sent[:7])
        assert (held[7:] == -1).all()  # it held nothing before
    plan_msgs = [i for i, k in enumerate(sch.messages.kind) if k == 1]
    assert [sch.messages.dropped[i] for i in plan_msgs] == [sent.size - 7] * 2
    assert [sch.messages.entries[i] for i in plan_msgs] == [sent.size] * 2


def test_a_perfect_channel_shares_the_teachers_table():
    g = tiny_graph()
    teacher = OracleTeacher(g, decision_ids=DECISIONS)
    swarm, sch = make_swarm([teacher], 3)
    arrive_home(swarm, sch, np.arange(3), tick=0, deliver=False)
    assert (swarm.arrays.plan == sch.current[0]).all()
    assert sch.book.plans[sch.current[0]] is teacher.plan()


def plan_messages(path):
    m = read_run(path, topics=["/messages"]).frame("/messages")
    return m, m[m["kind"] == "plan"]


def test_recorded_messages_match_the_channel_settings(tmp_path):
    sc = load_scenario(
        "small", {"episodes": 8, "seed": 2, "channel.noise": 0.05, "channel.bandwidth": 40}
    )
    run(RunConfig(scenario=sc, teachers=("dp",)), tmp_path / "run.mcap")
    m, plans = plan_messages(tmp_path / "run.mcap")
    n_entries = 3 * sc.nodes  # home + 2 sites, every node
    assert len(plans) >= 30  # a new plan per episode for each student that gets home
    assert (plans["entries"] == n_entries).all() and plans["accepted"].all()
    assert (plans["dropped"] == n_entries - 40).all()
    arrived = int((plans["entries"] - plans["dropped"]).sum())
    rate = plans["corrupted"].sum() / arrived
    assert abs(rate - 0.05) < band(0.05, arrived)
    others = m[m["kind"] != "plan"]
    assert (others[["entries", "corrupted", "dropped"]] == 0).all().all()


def test_recorded_messages_with_crossover_count_group_entries(tmp_path):
    sc = load_scenario(
        "small",
        {
            "episodes": 3,
            "seed": 2,
            "channel.noise": 0.1,
            "channel.bandwidth": 20,
            "students.crossover": True,
        },
    )
    run(RunConfig(scenario=sc, teachers=("oracle", "dp"), mix=True), tmp_path / "mix.mcap")
    _, plans = plan_messages(tmp_path / "mix.mcap")
    groups = plans["node"].str.count(",") + 1
    rows = np.where(groups == 2, 3, np.where(plans["node"] == DECISIONS[0], 1, 2))
    assert (plans["entries"] == rows * sc.nodes).all()
    assert set(groups) == {1, 2}
    acc, rej = plans[plans["accepted"]], plans[~plans["accepted"]]
    assert len(rej) > 0
    assert (acc["dropped"] == acc["entries"] - 20).all()
    assert (acc["corrupted"] <= 20).all()
    assert (rej[["corrupted", "dropped"]] == 0).all().all()


# --------------------------------------------------------------------- noise as mutation (§III.C)
SEEDS = (0, 1, 7)


def _runs(tmp_path, episodes: int, topics: list[str], **over) -> dict:
    """Explore-off DP runs of the small scenario, without and with channel noise, per seed."""
    out = {}
    for seed in SEEDS:
        for noise in (0.0, 0.05):
            sc = load_scenario(
                "small",
                {
                    "seed": seed,
                    "episodes": episodes,
                    "channel.noise": noise,
                    "students.explore": False,
                    **over,
                },
            )
            path = tmp_path / f"s{seed}-n{noise}.mcap"
            result = run(RunConfig(scenario=sc, teachers=("dp",)), path)
            out[seed, noise] = (result, read_run(path, topics=topics))
    return out


@pytest.fixture(scope="module")
def exploring(tmp_path_factory):
    """Without phantom edges in the teacher's map (``extra = 0``) no planned hop ever fails, so
    without noise nothing makes the robots leave the plan (no failure fallback, no loop guard)."""
    runs = _runs(
        tmp_path_factory.mktemp("explore"),
        10,
        ["/samples", "/teachers/dp/model"],
        **{"teacher_map.extra": 0.0},
    )
    out = {}
    for key, (_, rec) in runs.items():
        s = rec.frame("/samples")
        moves = s[~s["failed"]]
        models = rec.messages("/teachers/dp/model")

        def keys(msg):
            return set(zip(list(msg.edge_src), list(msg.edge_dst), strict=True))

        out[key] = {
            "edges": len(set(zip(moves["src"], moves["dst"], strict=True))),
            "failures": int(s["failed"].sum()),
            "discovered": len(keys(models[-1]) - keys(models[0])),
        }
    return out


def test_noise_makes_a_non_exploring_swarm_explore(exploring):
    for seed in SEEDS:
        quiet, loud = exploring[seed, 0.0], exploring[seed, 0.05]
        assert quiet["failures"] == loud["failures"] == 0, seed  # corrupted hops are real edges
        assert quiet["discovered"] == 0, seed  # following the plan exactly finds nothing new
        assert loud["edges"] > 2 * quiet["edges"], seed  # (measured: 12-15 vs 80-100)
    assert all(exploring[s, 0.05]["discovered"] > 0 for s in SEEDS)  # edges missing from the map


@pytest.fixture(scope="module")
def noisy(tmp_path_factory):
    """The default teacher map (missing and phantom edges: the DP teacher has things to learn)."""
    runs = _runs(tmp_path_factory.mktemp("noise"), 20, ["/rewards"])
    out = {}
    for key, (result, rec) in runs.items():
        r = rec.frame("/rewards")
        late = r[(r["kind"] == "dropoff") & (r["episode"] > 10)]
        out[key] = {
            "rewards": np.array(result.rewards("dp")),
            "late_deliveries": np.bincount(late["robot"], minlength=5),
        }
    return out


def test_noise_alone_still_improves_the_reward(noisy):
    """Without exploration, noise alone: no trap, a plateau, and learning where there is any.

    Measured (20 episodes, thousands; plateau = mean of the last 10 episodes), no noise / noise
    0.05: seed 0 first 59 / 41, plateau 142 / 98; seed 1 first 207 / 205, plateau 214 / 175 (its
    first plan is already as good as it gets: nothing to learn, noise only costs); seed 7 first
    56 / 54, plateau 155 / 173. Over seeds 0-7, 5 of 8 worlds leave something to learn and noise
    alone learns it in 3 of those 5 (in the others it gets 1.3x and 1.5x of its first episode).
    """
    learnable = []
    for seed in SEEDS:
        quiet, loud = noisy[seed, 0.0]["rewards"], noisy[seed, 0.05]["rewards"]
        for noise in (0.0, 0.05):
            run_ = noisy[seed, noise]
            r = run_["rewards"]
            # no robot trapped: each keeps delivering in the last 10 episodes (measured >= 30)
            assert (run_["late_deliveries"] >= 10).all(), (seed, noise, run_["late_deliveries"])
            # it does not decay: the last block of 5 episodes keeps the level of the block before
            # (measured: within 6%, or still rising - seed 0 with noise: +53%)
            assert r[-5:].mean() > 0.75 * r[-10:-5].mean(), (seed, noise, r)
        # noise costs some reward (measured 4-31% over these seeds and world draws), never the
        # swarm's ability to work
        assert loud[-10:].mean() > 0.6 * quiet[-10:].mean(), seed
        if quiet[-10:].mean() > 1.5 * quiet[0]:  # the first plan left something to learn ...
            learnable.append(seed)
            assert loud[-10:].mean() > 1.5 * loud[0], (seed, loud)  # ... noise alone learns it
    assert len(learnable) >= 2, learnable  # (seeds 0 and 7)
