"""The compiled reverse Dijkstra gives scipy's distances and predecessors, ties included."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from edlc._jit import JIT
from edlc.sim.generate import damage, generate_graph, teacher_map
from edlc.sim.graph import NavGraph
from edlc.sim.shortest import _row_chunks, reverse_dijkstra
from edlc.teachers.plan import compute_plan

pytestmark = pytest.mark.skipif(not JIT, reason="the kernel runs only compiled")


def assert_same_as_scipy(graph: NavGraph, targets: np.ndarray) -> None:
    dist0, pred0 = reverse_dijkstra(graph, targets, use_kernel=False)
    dist1, pred1 = reverse_dijkstra(graph, targets, use_kernel=True)
    assert dist1.dtype == np.float64 and pred1.dtype == np.int32
    assert np.array_equal(dist0, dist1)
    assert np.array_equal(pred0, pred1)


@st.composite
def tied_graphs(draw: st.DrawFn) -> NavGraph:
    """Small directed graphs with integer costs (0..3): many equal-cost paths, some zero costs."""
    n = draw(st.integers(1, 14))
    pairs = [(u, v) for u in range(n) for v in range(n) if u != v]
    chosen = (
        draw(st.lists(st.sampled_from(pairs), unique=True, max_size=len(pairs))) if pairs else []
    )
    costs = draw(st.lists(st.integers(0, 3), min_size=len(chosen), max_size=len(chosen)))
    src = [u for u, _ in chosen]
    dst = [v for _, v in chosen]
    return NavGraph.from_edges(src, dst, np.asarray(costs, float), np.zeros((n, 2)))


@settings(max_examples=150, deadline=None)
@given(tied_graphs())
def test_kernel_equals_scipy_on_tied_graphs(graph):
    assert_same_as_scipy(graph, np.arange(graph.n_nodes))


@pytest.mark.parametrize("seed", range(4))
def test_kernel_equals_scipy_on_paper_worlds_and_maps(seed):
    rng = np.random.default_rng(seed)
    world = generate_graph(200, rng)
    targets = np.concatenate([[world.home], world.sites])
    for graph in (world, teacher_map(world, rng), damage(world, rng, 0.5, 0.1, 0.5)):
        assert_same_as_scipy(graph, targets)


def test_kernel_equals_scipy_on_a_per_node_world_with_threads():
    rng = np.random.default_rng(5)
    world = generate_graph(600, rng, degree=12)
    model = teacher_map(world, rng, extra_degree=5)
    targets = np.arange(0, 600, 7)
    assert len(_row_chunks(targets.size)) > 1 or len(_row_chunks(10**6)) == 1  # one core: one
    assert_same_as_scipy(model, targets)


def test_row_chunks_cover_every_row_once():
    for k in (0, 1, 15, 16, 33, 501):
        rows = [r for a, b in _row_chunks(k) for r in range(a, b)]
        assert rows == list(range(k))


def test_compute_plan_is_the_same_with_either_path(monkeypatch):
    import edlc.sim.shortest as shortest

    world = generate_graph(120, np.random.default_rng(9), degree=10)
    plans = []
    for work in (10**12, 0):  # scipy, then the kernel
        monkeypatch.setattr(shortest, "KERNEL_MIN_WORK", work)
        plans.append(compute_plan(world, teacher="dp"))
    assert plans[0].digest() == plans[1].digest()


def test_the_same_graph_again_returns_copies_of_the_last_result():
    graph = generate_graph(80, np.random.default_rng(2), degree=8)
    targets = np.arange(10)
    dist, pred = reverse_dijkstra(graph, targets, use_kernel=True)
    dist[:] = -1.0  # the caller owns what it gets
    pred[:] = 7
    again = reverse_dijkstra(graph, targets, use_kernel=True)
    fresh = reverse_dijkstra(graph, targets, use_kernel=False)
    assert np.array_equal(again[0], fresh[0]) and np.array_equal(again[1], fresh[1])
    other = reverse_dijkstra(graph, targets[:5], use_kernel=True)
    assert np.array_equal(other[0], fresh[0][:5])
