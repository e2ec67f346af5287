"""The array (numpy) form of the DP teacher's fold, as it was before the compiled one.

The oracle of ``test_fold_kernel.py``: :func:`edlc.teachers.dp.fold_samples` must give these
bits (the model, the occurrences and the stats).
"""

import numpy as np

from edlc.sim.graph import NavGraph
from edlc.sim.rescue.samples import Samples
from edlc.teachers.dp import FoldStats, _ratio


def numpy_fold(
    graph: NavGraph,
    occurrences: np.ndarray,
    samples: Samples,
    *,
    initial_occurrences: float = 1.0,
) -> tuple[NavGraph, np.ndarray, FoldStats]:
    """:func:`edlc.teachers.dp.fold_samples` as numpy arrays (the compiled fold's oracle)."""
    n, m = graph.n_nodes, graph.n_edges  # (the inputs are valid: the tests make them)
    total = len(samples)
    if total == 0:
        return graph, occurrences, FoldStats(0, 0, 0, 0, 0, float("nan"))
    keys = samples.src.astype(np.int64) * n + samples.dst
    order = np.argsort(keys, kind="stable")
    k, s, f = keys[order], samples.cost[order], samples.failed[order]
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    n_groups = starts.size
    gid = np.repeat(np.arange(n_groups), np.diff(np.r_[starts, total]))
    pos = np.arange(total) - starts[gid]
    gkey = k[starts]
    e0 = np.asarray(graph.edge_index(gkey // n, gkey % n))
    known = e0 >= 0

    last_fail = np.full(n_groups, -1, dtype=np.int64)
    np.maximum.at(last_fail, gid, np.where(f, pos, -1))
    tail = ~f & (pos > last_fail[gid])
    tail_cnt = np.bincount(gid[tail], minlength=n_groups).astype(np.float64)
    tail_sum = np.bincount(gid[tail], weights=s[tail], minlength=n_groups)
    first = np.zeros(n_groups)
    tail_idx = np.flatnonzero(tail)
    groups_with_tail, first_at = np.unique(gid[tail_idx], return_index=True)
    first[groups_with_tail] = s[tail_idx[first_at]]

    base = known & (last_fail < 0)  # edge in the model when the tail starts
    created = ~base & (tail_cnt > 0)
    final = base | created
    w0 = np.where(base, occurrences[np.maximum(e0, 0)] if m else 0.0, 0.0)
    m0 = np.where(base, graph.cost[np.maximum(e0, 0)] if m else 0.0, 0.0)
    w_new = np.where(base, w0 + tail_cnt, initial_occurrences + tail_cnt - 1)
    sum_new = np.where(base, w0 * m0 + tail_sum, initial_occurrences * first + tail_sum - first)
    mean_new = np.divide(sum_new, w_new, out=np.zeros(n_groups), where=w_new > 0)

    n_fail = int(np.count_nonzero(f))
    # Moves on edges the model knew and kept: deviation from the running mean before each sample
    # (cumulated deviations: exact samples give exactly 0).
    counted = base[gid]
    ek = np.maximum(e0, 0)[gid]
    prior_w = np.where(counted, occurrences[ek] if m else 0.0, 0.0)
    prior_m = np.where(counted, graph.cost[ek] if m else 0.0, 0.0)
    dev = np.where(counted, s - prior_m, 0.0)
    cs = np.cumsum(dev)
    excl = cs - dev - (cs[starts] - dev[starts])[gid]
    before = prior_m + excl / np.where(counted, prior_w + pos, 1.0)
    moves_diff = float(np.abs(np.where(counted, s - before, 0.0)).sum())
    moves_total = float(np.abs(np.where(counted, before, 0.0)).sum())
    ratio = float("inf") if n_fail or not np.all(known) else _ratio(moves_diff, moves_total)
    mean_cost = float(graph.cost.mean()) if m else 0.0

    keep = np.ones(m, dtype=bool)
    keep[e0[known & ~final]] = False
    cost = graph.cost.copy()
    occ = occurrences.copy()
    upd = known & final
    cost[e0[upd]] = mean_new[upd]
    occ[e0[upd]] = w_new[upd]
    add = ~known & final
    new_keys = np.concatenate([graph.keys[keep], gkey[add]])
    new_cost = np.concatenate([cost[keep], mean_new[add]])
    new_occ = np.concatenate([occ[keep], w_new[add]])
    srt = np.argsort(new_keys, kind="stable")
    new_keys, new_cost, new_occ = new_keys[srt], new_cost[srt], new_occ[srt]
    model = graph.with_edges(new_keys // n, new_keys % n, np.maximum(new_cost, 0.0))
    stats = FoldStats(
        n_samples=total,
        n_moves=total - n_fail,
        n_failures=n_fail,
        n_new_edges=int(np.count_nonzero(add)),
        n_deleted_edges=int(np.count_nonzero(known & ~final)),
        ratio=ratio,
        moves_diff=moves_diff,
        moves_total=moves_total,
        failure_cost=int(np.count_nonzero(known & (last_fail >= 0))) * mean_cost,
    )
    return model, new_occ, stats
