"""Per-node density (graph.degree, damage add_degree, teacher_map extra_degree): small sizes."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from edlc.sim.generate import (
    MIN_COST,
    _bridge_pairs,
    _sample_absent_pairs,
    _short_pairs,
    damage,
    generate_graph,
    teacher_map,
)
from edlc.sim.graph import GraphError, NavGraph
from edlc.sim.scenario import DamageEvent, ScenarioError, load_scenario, preset


def pairs(g: NavGraph) -> set[tuple[int, int]]:
    up = g.src < g.dst
    return set(zip(g.src[up].tolist(), g.dst[up].tolist(), strict=True))


sizes = st.integers(3, 60)  # 2 nodes cannot hold the default 2 sites
degrees = st.floats(0.0, 30.0, allow_nan=False)
seeds = st.integers(0, 2**32 - 1)


@settings(max_examples=60, deadline=None)
@given(n=sizes, degree=degrees, seed=seeds)
def test_per_node_world_is_the_paper_kind_of_graph(n, degree, seed):
    g = generate_graph(n, np.random.default_rng(seed), degree=degree)
    assert g.n_nodes == n and g.home == 0
    assert g.sites.tolist() == list(range(1, max(2, n // 20) + 1))
    assert np.all(g.coords == np.round(g.coords))
    assert g.coords.min() >= 0 and g.coords.max() <= 500
    assert g.is_symmetric()
    assert g.is_strongly_connected()
    assert np.array_equal(g.cost, np.maximum(g.edge_lengths(), MIN_COST))


@settings(max_examples=40, deadline=None)
@given(n=st.integers(20, 60), degree=st.floats(2.0, 12.0), seed=seeds)
def test_mean_degree_is_the_target(n, degree, seed):
    # (Dense small graphs cannot reach it: the short pairs deleted are not added back, e.g.
    # 71 of 80 edges at n = 20, degree 8, seed 63.)
    assume(degree <= n / 4)
    g = generate_graph(n, np.random.default_rng(seed), degree=degree)
    target = round(degree * n / 2)
    extra = g.n_edges // 2 - target  # bridges from the reconnection only
    assert 0 <= extra < n / 2
    assert abs(g.n_edges / n - degree) < 1.0 + 1.0 / n


def test_degree_above_n_minus_1_adds_every_absent_pair():
    g = generate_graph(12, np.random.default_rng(3), degree=50)
    short = _short_pairs(g.coords, 1.0)
    start = set(zip(short[0].tolist(), short[1].tolist(), strict=True))
    every = {(i, j) for i in range(12) for j in range(i + 1, 12)}
    assert every - start <= pairs(g)  # deleted short pairs are not added back, as in the paper


@settings(max_examples=30, deadline=None)
@given(n=sizes, degree=degrees, seed=seeds)
def test_deterministic_per_seed(n, degree, seed):
    a = generate_graph(n, np.random.default_rng(seed), degree=degree)
    b = generate_graph(n, np.random.default_rng(seed), degree=degree)
    assert a == b and a.digest() == b.digest()


def test_different_seeds_differ_and_the_stream_is_pinned():
    a = generate_graph(50, np.random.default_rng(1), degree=6)
    b = generate_graph(50, np.random.default_rng(2), degree=6)
    assert a != b
    # The draws are part of the recorded world: a change here changes every per-node world.
    assert a.digest()[:16] == "6138e50fb82e003c"


def test_sampled_pairs_are_distinct_absent_and_uniform():
    n = 30
    existing = np.array([0 * n + 1, 2 * n + 5, 7 * n + 9], np.int64)
    counts = np.zeros((n, n))
    for seed in range(200):
        i, j = _sample_absent_pairs(n, existing, 40, np.random.default_rng(seed))
        keys = i * n + j
        assert keys.size == 40 and np.all(i < j) and np.all(np.diff(keys) > 0)
        assert not np.isin(keys, existing).any()
        counts[i, j] += 1
    free = np.triu(np.ones((n, n), bool), 1)
    free[0, 1] = free[2, 5] = free[7, 9] = False
    assert counts[~free].sum() == 0
    expected = 200 * 40 / free.sum()  # about 18.6 per pair
    assert 0.5 * expected < counts[free].mean() < 1.5 * expected
    assert counts[free].max() < 4 * expected


def test_sampling_caps_at_the_absent_pairs():
    i, _ = _sample_absent_pairs(5, np.array([1, 2], np.int64), 100, np.random.default_rng(0))
    assert i.size == 10 - 2


def test_bridges_join_each_component_to_the_largest_by_its_shortest_pair():
    coords = np.array([[0, 0], [1, 0], [2, 0], [10, 0], [11, 0], [30, 0]], float)
    i, j = np.array([0, 1, 3]), np.array([1, 2, 4])  # {0,1,2}, {3,4}, {5}
    bi, bj = _bridge_pairs(coords, i, j)
    assert sorted(zip(bi.tolist(), bj.tolist(), strict=True)) == [(2, 3), (2, 5)]


def test_damage_and_teacher_map_per_node():
    world = generate_graph(60, np.random.default_rng(4), degree=8)
    hurt = damage(world, np.random.default_rng(5), 0.5, 0.0, 0.5, add_degree=4)
    assert hurt.is_symmetric() and hurt.is_strongly_connected()
    kept = len(pairs(world) & pairs(hurt))
    assert 0.3 * world.n_edges / 2 < kept < 0.7 * world.n_edges / 2
    assert len(pairs(hurt) - pairs(world)) >= round(4 * 60 / 2)  # new pairs (+ bridges)
    tmap = teacher_map(world, np.random.default_rng(6), extra_degree=3)
    phantoms = pairs(tmap) - pairs(world)
    assert len(phantoms) == round(3 * 60 / 2)
    assert tmap.is_symmetric() and tmap.cost.min() >= MIN_COST


def test_bad_degrees_raise():
    with pytest.raises(GraphError):
        generate_graph(10, np.random.default_rng(0), degree=-1)
    with pytest.raises(GraphError):
        world = generate_graph(10, np.random.default_rng(0))
        damage(world, np.random.default_rng(0), 0, 0, 0, add_degree=float("nan"))


def test_scenario_fields_and_the_large_preset():
    large = preset("large")
    assert (large.nodes, large.robots, large.n_sites) == (10_000, 10_000, 500)
    assert (large.episodes, large.ticks) == (10, 250)
    assert large.graph.degree == 20.0 and large.teacher_map.extra_degree == 9.0
    assert "degree = 20.0" in large.to_toml()
    small = load_scenario("small", {"graph.degree": 6, "teacher_map.extra_degree": 2})
    g = small.generate_graph(np.random.default_rng(0))
    assert g.n_nodes == 30 and g.is_strongly_connected()
    assert small.teacher_map.apply(g, np.random.default_rng(1)).n_nodes == 30


def test_the_huge_preset_is_large_ten_times_over():
    huge, large = preset("huge"), preset("large")
    assert (huge.nodes, huge.robots) == (10 * large.nodes, 10 * large.robots)
    assert huge.graph.degree == large.graph.degree and huge.n_sites == large.n_sites
    assert huge.teacher_map.extra_degree == large.teacher_map.extra_degree
    with pytest.raises(ScenarioError, match=r"without graph\.degree"):
        load_scenario("huge", {"graph.degree": None})


def test_unset_density_fields_are_not_dumped():
    sc = load_scenario("paper-catastrophic")
    data = sc.to_dict()
    assert "degree" not in data["graph"] and "extra_degree" not in data["teacher_map"]
    assert "add_degree" not in data["damage"][0] and data["damage"][0]["p_add"] == 0.1
    assert "degree" not in sc.to_toml()


def test_damage_event_takes_one_of_p_add_and_add_degree():
    event = DamageEvent(every=2, p_delete=0.1, add_degree=3.0)
    assert event.model_dump()["add_degree"] == 3.0 and "p_add" not in event.model_dump()
    world = generate_graph(40, np.random.default_rng(0), degree=6)
    assert event.apply(world, np.random.default_rng(1)).is_strongly_connected()
    with pytest.raises(ScenarioError, match=r"damage\.0\.p_add: required"):
        load_scenario("small", {"damage": [{"every": 2, "p_delete": 0.1}]})
    with pytest.raises(ScenarioError, match="only one of p_add and add_degree"):
        load_scenario(
            "small", {"damage": [{"every": 2, "p_delete": 0.1, "p_add": 0.1, "add_degree": 2.0}]}
        )
