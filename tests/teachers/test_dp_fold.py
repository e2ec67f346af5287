"""Folding samples into a DP teacher's model: vectorized fold == one-by-one reference."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from teacher_helpers import small_graphs

from edlc.sim.graph import NavGraph
from edlc.sim.rescue.samples import Samples, SamplesError
from edlc.teachers.dp import fold_samples, prediction_error


def reference_fold(graph, occ, rows, w_init=1.0):
    """The original update_edge_rewards, one sample at a time, on a dict."""
    edges = {
        (int(u), int(v)): [float(c), float(o)]
        for u, v, c, o in zip(graph.src, graph.dst, graph.cost, occ, strict=True)
    }
    total = diff = 0.0
    for u, v, c, failed in rows:
        key = (u, v)
        if failed:
            edges.pop(key, None)
            total, diff = total + 1, math.inf
        elif key in edges:
            old, o = edges[key]
            edges[key] = [old + (c - old) / (o + 1), o + 1]
            total += abs(old)
            diff += abs(c - old)
        else:
            edges[key] = [c, w_init]
            total, diff = total + 1, math.inf
    ratio = math.nan if not rows else (diff / total if total else (0.0 if diff == 0 else math.inf))
    return edges, ratio


def as_samples(rows):
    if not rows:
        return Samples.empty()
    u, v, c, f = zip(*rows, strict=True)
    return Samples.build(list(u), list(v), list(c), list(f), robot=0, tick=np.arange(len(rows)))


@st.composite
def graph_and_rows(draw):
    graph = draw(small_graphs(min_nodes=2, max_nodes=5))
    n = graph.n_nodes
    pairs = [(u, v) for u in range(n) for v in range(n) if u != v]
    known = list(zip(graph.src.tolist(), graph.dst.tolist(), strict=True))
    pair = st.sampled_from(known) if known and draw(st.booleans()) else st.sampled_from(pairs)
    rows = draw(
        st.lists(
            st.tuples(
                pair, st.floats(0.5, 50), st.booleans() if draw(st.booleans()) else st.just(False)
            ),
            max_size=25,
        )
    )
    occ = np.array(
        draw(
            st.lists(
                st.sampled_from([1.0, 2.0, 5.0]), min_size=graph.n_edges, max_size=graph.n_edges
            )
        )
    )
    return graph, occ, [(u, v, c, f) for (u, v), c, f in rows]


@settings(max_examples=200, deadline=None)
@given(graph_and_rows(), st.sampled_from([1.0, 3.0]))
def test_vectorized_fold_equals_sequential_reference(data, w_init):
    graph, occ, rows = data
    model, new_occ, stats = fold_samples(graph, occ, as_samples(rows), initial_occurrences=w_init)
    ref_edges, ref_ratio = reference_fold(graph, occ, rows, w_init)
    got = {
        (int(u), int(v)): (c, o)
        for u, v, c, o in zip(model.src, model.dst, model.cost, new_occ, strict=True)
    }
    assert got.keys() == ref_edges.keys()
    for key, (c, o) in got.items():
        assert c == pytest.approx(ref_edges[key][0], rel=1e-9)
        assert o == ref_edges[key][1]
    if math.isnan(ref_ratio) or math.isinf(ref_ratio):
        assert (math.isnan(stats.ratio) and math.isnan(ref_ratio)) or stats.ratio == ref_ratio
    else:
        assert stats.ratio == pytest.approx(ref_ratio, rel=1e-9, abs=1e-12)
    before = set(zip(graph.src.tolist(), graph.dst.tolist(), strict=True))
    assert stats.n_new_edges == len(got.keys() - before)
    assert stats.n_deleted_edges == len(before - got.keys())
    assert stats.n_failures == sum(f for *_, f in rows)
    assert stats.n_samples == len(rows)


def one_edge() -> NavGraph:
    return NavGraph.from_edges([0, 1], [1, 0], [10.0, 10.0], np.zeros((3, 2)))


def test_running_mean_update():
    g = one_edge()
    model, occ, stats = fold_samples(
        g, np.ones(2), as_samples([(0, 1, 20.0, False), (0, 1, 30.0, False)])
    )
    assert model.edge_cost(0, 1) == pytest.approx(20.0)  # (10 + 20 + 30) / 3
    assert occ[model.edge_index(0, 1)] == 3.0
    assert model.edge_cost(1, 0) == 10.0
    # |20 - 10| + |30 - 15| over |10| + |15|
    assert stats.ratio == pytest.approx(1.0)
    assert (stats.n_new_edges, stats.n_deleted_edges, stats.n_failures) == (0, 0, 0)


def test_discovered_edge_is_added():
    model, occ, stats = fold_samples(one_edge(), np.ones(2), as_samples([(1, 2, 7.0, False)]))
    assert model.edge_cost(1, 2) == 7.0 and occ[model.edge_index(1, 2)] == 1.0
    assert not model.has_edge(2, 1)  # one direction only
    assert stats.n_new_edges == 1 and stats.ratio == math.inf


def test_failed_edge_is_deleted_and_may_come_back():
    model, _, stats = fold_samples(one_edge(), np.ones(2), as_samples([(0, 1, 100.0, True)]))
    assert not model.has_edge(0, 1) and model.has_edge(1, 0)
    assert stats.n_deleted_edges == 1 and stats.ratio == math.inf
    back, occ, _ = fold_samples(
        one_edge(),
        np.ones(2),
        as_samples([(0, 1, 100.0, True), (0, 1, 4.0, False), (0, 1, 6.0, False)]),
    )
    assert back.edge_cost(0, 1) == pytest.approx(5.0)  # a new edge: mean of the new samples
    assert occ[back.edge_index(0, 1)] == 2.0


def test_exact_samples_give_zero_ratio():
    _, _, stats = fold_samples(one_edge(), np.ones(2), as_samples([(0, 1, 10.0, False)] * 3))
    assert stats.ratio == 0.0


def test_no_samples_changes_nothing():
    g = one_edge()
    model, _occ, stats = fold_samples(g, np.ones(2), Samples.empty())
    assert model is g and math.isnan(stats.ratio) and stats.n_samples == 0


def test_bad_samples_raise():
    g = one_edge()
    with pytest.raises(SamplesError, match="out of range"):
        fold_samples(g, np.ones(2), as_samples([(0, 5, 1.0, False)]))
    with pytest.raises(SamplesError, match="itself"):
        fold_samples(g, np.ones(2), as_samples([(1, 1, 1.0, False)]))
    with pytest.raises(SamplesError, match="finite"):
        fold_samples(g, np.ones(2), as_samples([(0, 1, math.inf, False)]))
    with pytest.raises(ValueError):
        fold_samples(g, np.ones(3), as_samples([(0, 1, 1.0, False)]))


def test_prediction_error_of_a_fixed_model():
    g = one_edge()
    assert prediction_error(g, as_samples([(0, 1, 10.0, False)])) == 0.0
    assert prediction_error(g, as_samples([(0, 1, 15.0, False), (1, 0, 5.0, False)])) == 0.5
    assert prediction_error(g, as_samples([(0, 1, 10.0, True)])) == math.inf
    assert prediction_error(g, as_samples([(0, 2, 10.0, False)])) == math.inf
    assert math.isnan(prediction_error(g, Samples.empty()))
