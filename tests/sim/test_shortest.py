"""The compiled reverse Dijkstra gives scipy's distances and predecessors, ties included."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from edlc._jit import JIT
from edlc.sim.generate import damage, generate_graph, teacher_map
from edlc.sim.graph import NavGraph
from edlc.sim.shortest import _reversed, _row_chunks, reverse_dijkstra, round_trip_hops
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


def _reversed_by_argsort(graph: NavGraph) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reversed CSR as it was built before the compiled counting sort (a stable argsort)."""
    order = np.argsort(graph.indices, kind="stable")
    counts = np.bincount(graph.indices, minlength=graph.n_nodes)
    indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return indptr, graph.src[order].astype(np.int32), graph.cost[order]


def _round_trips_by_argmin(graph: NavGraph, targets: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Each target's round-trip hop by ``np.argmin`` (first minimum), -1 without a finite one."""
    hops = np.full(targets.size, -1, dtype=np.int32)
    for k, t in enumerate(targets.tolist()):
        lo, hi = graph.indptr[t], graph.indptr[t + 1]
        if hi > lo:
            around = graph.cost[lo:hi] + dist[k, graph.indices[lo:hi]]
            best = int(np.argmin(around))
            hops[k] = graph.indices[lo + best] if np.isfinite(around[best]) else -1
    return hops


def assert_plan_helpers_exact(graph: NavGraph, targets: np.ndarray) -> None:
    """The compiled reversed CSR and round-trip hops equal the numpy reference, bit for bit."""
    for got, want in zip(_reversed(graph), _reversed_by_argsort(graph), strict=True):
        assert got.dtype == want.dtype and np.array_equal(got, want)
    dist, pred = reverse_dijkstra(graph, targets, use_kernel=False)
    hops = pred.copy()
    round_trip_hops(graph, targets, dist, hops)
    assert np.array_equal(
        hops[np.arange(targets.size), targets], _round_trips_by_argmin(graph, targets, dist)
    )
    untouched = np.ones(pred.shape, dtype=bool)
    untouched[np.arange(targets.size), targets] = False
    assert np.array_equal(hops[untouched], pred[untouched])


@settings(max_examples=150, deadline=None)
@given(tied_graphs(), st.randoms(use_true_random=False))
def test_reversed_csr_and_round_trips_equal_numpy_on_tied_graphs(graph, rnd):
    # Integer costs 0..3: equal round trips (the first in edge order wins), unreachable targets.
    targets = np.array([rnd.randrange(graph.n_nodes) for _ in range(rnd.randint(1, 5))])
    assert_plan_helpers_exact(graph, targets)


@pytest.mark.parametrize("seed", range(3))
def test_plans_on_damaged_and_folded_worlds_equal_scipys(seed, monkeypatch):
    import edlc.sim.shortest as shortest

    rng = np.random.default_rng(seed)
    world = generate_graph(200, rng)
    targets = np.concatenate([[world.home], world.sites])
    graphs = [world, teacher_map(world, rng), damage(world, rng, 0.5, 0.1, 0.5)]
    graphs.append(damage(graphs[1], rng, 0.2, 0.3, 0.0))
    for graph in graphs:
        assert_plan_helpers_exact(graph, targets)
        plans = []
        for work in (10**12, 0):  # scipy, then the kernel
            monkeypatch.setattr(shortest, "KERNEL_MIN_WORK", work)
            monkeypatch.setattr(shortest, "_last", None)
            plans.append(compute_plan(graph, teacher="dp"))
        assert plans[0].digest() == plans[1].digest()


def test_paper_scale_plans_take_the_kernel():
    import edlc.sim.shortest as shortest

    world = generate_graph(200, np.random.default_rng(0))
    targets = np.concatenate([[world.home], world.sites])
    assert targets.size * world.n_edges >= shortest.KERNEL_MIN_WORK
