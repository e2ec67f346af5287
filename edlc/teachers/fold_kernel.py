"""The DP teacher's fold of samples into its model, compiled: the arithmetic of the array form.

:func:`fold_groups` does what the array form of :func:`~edlc.teachers.dp.fold_samples` did with
numpy (sorts, ``bincount``, ``maximum.at``, ``unique``, ``cumsum``), with the same operations in
the same order, so the model, the occurrences and the update ratio are the same bits
(``tests/teachers/test_fold_kernel.py`` compares it with that numpy form on random folds). It
costs one pass per step instead of a sort each: at 250,000 samples (1,000 robots, one episode)
the numpy form took 58 ms a fold.

1. The samples are grouped by edge ``(src, dst)`` in key order, in the order they happened within
   a group: a stable counting sort by ``dst``, then by ``src`` (two passes, no comparisons).
2. Per group: the last failure, the *tail* (the moves after it: what the edge's new mean is made
   of), its count, its sum in order (as ``bincount`` adds) and its first cost; whether the model
   had the edge, and the edge's new mean and weight.
3. Per sample, in the sorted order: the deviation from the running mean before it, through one
   running sum over all samples (``numpy.cumsum``'s order), for the update ratio. The two sums of
   the ratio are left to numpy (``|...|.sum()`` is pairwise there), over the arrays written here.
4. The new edge list: the model's kept edges and the discovered ones merged in key order.

Only ``+ - * /``, comparisons and ``abs`` touch the floats (the same bits on every CPU).
"""

from __future__ import annotations

import numpy as np

from edlc._jit import njit

__all__ = ["fold_groups"]


@njit(inline="always")
def _counting_pass(key_of, source, into, count):
    """``into``: ``source`` stably sorted by ``key_of`` (``count``: ``n + 1`` scratch)."""
    count[:] = 0
    for j in range(key_of.shape[0]):
        count[key_of[j] + 1] += 1
    for v in range(count.shape[0] - 1):
        count[v + 1] += count[v]
    for t in range(source.shape[0]):
        j = source[t]
        slot = count[key_of[j]]
        into[slot] = j
        count[key_of[j]] = slot + 1


@njit
def _by_edge(n, src, dst, order):
    """``order``: the samples sorted by ``(src, dst)``, stable (LSD counting sort, ``n`` keys)."""
    total = src.shape[0]
    by_dst = np.empty(total, np.int64)
    count = np.empty(n + 1, np.int64)
    _counting_pass(dst, np.arange(total), by_dst, count)
    _counting_pass(src, by_dst, order, count)


@njit
def fold_groups(model, samples, initial_occurrences, out):
    """Fold ``samples`` into ``model`` (see the module); the counts of the fold.

    Args:
        model: ``(n, indptr, indices, cost, keys, occurrences)``: the model's CSR arrays, its
            edge keys ``src * n + dst`` (sorted) and each edge's samples counted so far.
        samples: ``(src, dst, cost, failed)`` in the order they happened (checked by the caller).
        initial_occurrences: The weight of the first sample of a discovered edge.
        out: ``(new_keys, new_cost, new_occ, deviation, prior)``: the new model's edges, room for
            ``m + len(samples)``; and per sample in the sorted order ``|sample - running mean
            before it|`` and ``|running mean before it|`` (0 where the model did not keep the
            edge from before the sample's group).

    Returns:
        ``(edges, added, deleted, known_failed, all_known)``: the new model's edges (the first
        ``edges`` of ``out``'s), the edges discovered, the edges deleted, the known edges with a
        failure among the samples, and whether every sampled edge was in the model.
    """
    n, indptr, indices, cost, keys, occurrences = model
    src, dst, s_cost, failed = samples
    new_keys, new_cost, new_occ, deviation, prior = out
    total = src.shape[0]
    m = keys.shape[0]
    order = np.empty(total, np.int64)
    _by_edge(n, src, dst, order)
    # -- groups: key, start, last failure, the model's edge ----------------------------------
    group = np.empty(total, np.int64)
    start = np.empty(total + 1, np.int64)
    last_fail = np.empty(total, np.int64)
    edge = np.empty(total, np.int64)
    g = -1
    previous = -1
    for t in range(total):
        j = order[t]
        key = np.int64(src[j]) * n + dst[j]
        if key != previous:
            g += 1
            start[g] = t
            last_fail[g] = -1
            previous = key
            e0 = -1
            for e in range(indptr[src[j]], indptr[src[j] + 1]):
                if indices[e] == dst[j]:
                    e0 = e
                    break
            edge[g] = e0
        group[t] = g
        if failed[j]:
            last_fail[g] = t - start[g]
    n_groups = g + 1
    start[n_groups] = total
    # -- per group: the tail after the last failure, the new mean and weight -----------------
    base = np.empty(n_groups, np.bool_)
    final = np.empty(n_groups, np.bool_)
    mean_new = np.empty(n_groups)
    w_new = np.empty(n_groups)
    added = 0
    deleted = 0
    known_failed = 0
    all_known = True
    for g in range(n_groups):
        tail_cnt = 0.0
        tail_sum = 0.0
        first = 0.0
        for t in range(start[g] + last_fail[g] + 1, start[g + 1]):
            j = order[t]
            if tail_cnt == 0.0:
                first = s_cost[j]
            tail_cnt += 1.0
            tail_sum += s_cost[j]
        known = edge[g] >= 0
        all_known = all_known and known
        base[g] = known and last_fail[g] < 0
        final[g] = base[g] or tail_cnt > 0
        if base[g]:
            w0 = occurrences[edge[g]]
            m0 = cost[edge[g]]
            w_new[g] = w0 + tail_cnt
            sum_new = w0 * m0 + tail_sum
        else:
            w_new[g] = initial_occurrences + tail_cnt - 1
            sum_new = initial_occurrences * first + tail_sum - first
        mean_new[g] = sum_new / w_new[g] if w_new[g] > 0 else 0.0
        if known and last_fail[g] >= 0:
            known_failed += 1
        if known and not final[g]:
            deleted += 1
        if not known and final[g]:
            added += 1
    # -- per sample: the deviation from the running mean before it (numpy.cumsum's order) -------
    running = 0.0
    at_start = 0.0  # the running sum before the group's first sample
    for t in range(total):
        j = order[t]
        g = group[t]
        counted = base[g]
        prior_w = occurrences[edge[g]] if counted else 0.0
        prior_m = cost[edge[g]] if counted else 0.0
        dev = s_cost[j] - prior_m if counted else 0.0
        running += dev
        if t == start[g]:
            at_start = running - dev
        excl = (running - dev) - at_start
        if counted:
            before = prior_m + excl / (prior_w + (t - start[g]))
            deviation[t] = abs(s_cost[j] - before)
            prior[t] = abs(before)
        else:
            deviation[t] = 0.0
            prior[t] = 0.0
    # -- the new edges: the kept ones and the discovered ones, merged by key ---------------------
    change = np.full(m, -1, np.int64)  # each model edge's group (-1: not sampled)
    for g in range(n_groups):
        if edge[g] >= 0:
            change[edge[g]] = g
    w = 0
    g = 0
    for e in range(m + 1):
        key = keys[e] if e < m else np.int64(n) * n
        while g < n_groups:  # discovered edges before this key
            j = order[start[g]]
            gkey = np.int64(src[j]) * n + dst[j]
            if gkey > key:
                break
            if edge[g] < 0 and final[g]:
                new_keys[w] = gkey
                new_cost[w] = mean_new[g]
                new_occ[w] = w_new[g]
                w += 1
            g += 1
        if e == m:
            break
        h = change[e]
        if h < 0:
            new_keys[w] = key
            new_cost[w] = cost[e]
            new_occ[w] = occurrences[e]
            w += 1
        elif final[h]:
            new_keys[w] = key
            new_cost[w] = mean_new[h]
            new_occ[w] = w_new[h]
            w += 1
    return w, added, deleted, known_failed, all_known
