"""The compiled fold against its numpy form: the same model, occurrences and stats, bit for bit.

The DP teacher's fold (:func:`edlc.teachers.dp.fold_samples`, compiled passes in
:mod:`edlc.teachers.fold_kernel`) replaced an array form written with numpy's sorts and
``bincount``; every recorded run depends on the two giving the same bits. Here random folds
compare them: repeated edges, failures before, between and after moves, discovered edges, zero
and non-integer costs, ``-0.0``, any occurrence weights, and folds of thousands of samples.
"""

from __future__ import annotations

import numpy as np
from fold_reference import numpy_fold
from hypothesis import given, settings
from hypothesis import strategies as st
from teacher_helpers import small_graphs

from edlc.sim.graph import NavGraph
from edlc.sim.rescue.samples import Samples
from edlc.teachers.dp import fold_samples

COSTS = st.one_of(
    st.sampled_from([0.0, -0.0, 1.0, 2.5, 10.0]),
    st.floats(0.0, 100.0, allow_nan=False, allow_infinity=False),
)


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a).tobytes()


def assert_same_fold(graph: NavGraph, occ: np.ndarray, samples: Samples, w: float) -> None:
    got_model, got_occ, got = fold_samples(graph, occ, samples, initial_occurrences=w)
    want_model, want_occ, want = numpy_fold(graph, occ, samples, initial_occurrences=w)
    assert _bits(got_model.keys) == _bits(want_model.keys)
    assert _bits(got_model.cost) == _bits(want_model.cost)
    assert _bits(got_occ) == _bits(want_occ)
    assert repr(got) == repr(want)  # (repr: nan == nan, and the float bits in full)


@st.composite
def folds(draw):
    graph = draw(small_graphs(min_nodes=2, max_nodes=7))
    n = graph.n_nodes
    pairs = [(u, v) for u in range(n) for v in range(n) if u != v]
    known = list(zip(graph.src.tolist(), graph.dst.tolist(), strict=True))
    pair = st.sampled_from(known) if known and draw(st.booleans()) else st.sampled_from(pairs)
    rows = draw(st.lists(st.tuples(pair, COSTS, st.booleans()), max_size=40))
    occ = np.array(draw(st.lists(st.sampled_from([1.0, 2.0, 3.5, 7.0]), min_size=graph.n_edges,
                                 max_size=graph.n_edges)), dtype=np.float64)  # fmt: skip
    if not rows:
        return graph, occ, Samples.empty()
    u = [p[0] for p, _, _ in rows]
    v = [p[1] for p, _, _ in rows]
    c = [c for _, c, _ in rows]
    f = [f for _, _, f in rows]
    return graph, occ, Samples.build(list(u), list(v), list(c), list(f), robot=0,
                                     tick=np.arange(len(rows)))  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(folds(), st.sampled_from([1.0, 0.5, 3.0]))
def test_the_compiled_fold_is_the_numpy_fold(data, w) -> None:
    graph, occ, samples = data
    assert_same_fold(graph, occ, samples, w)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(20, 60), st.integers(1, 5000))
def test_the_compiled_fold_is_the_numpy_fold_on_large_folds(seed, n, total) -> None:
    rng = np.random.default_rng(seed)
    m = n * 4
    keys = np.unique(rng.integers(0, n * n, m))
    src, dst = keys // n, keys % n
    keep = src != dst
    src, dst = src[keep], dst[keep]
    cost = rng.random(src.size) * 20.0
    graph = NavGraph.from_edges(src, dst, cost, np.zeros((n, 2)))
    occ = rng.integers(1, 9, graph.n_edges).astype(np.float64)
    # mostly the model's edges (with a few of its costs exactly), some new ones, some failures
    pick = rng.integers(0, graph.n_edges, total)
    s_src, s_dst = graph.src[pick].astype(np.int64), graph.dst[pick].astype(np.int64)
    new = rng.random(total) < 0.1
    s_src[new] = rng.integers(0, n, int(new.sum()))
    s_dst[new] = (s_src[new] + 1 + rng.integers(0, n - 1, int(new.sum()))) % n
    s_cost = np.where(rng.random(total) < 0.3, graph.cost[pick], rng.random(total) * 30.0)
    failed = rng.random(total) < 0.05
    samples = Samples.build(s_src, s_dst, s_cost, failed, robot=0, tick=np.arange(total))
    assert_same_fold(graph, occ, samples, float(rng.choice([1.0, 2.0])))
