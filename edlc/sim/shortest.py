"""Shortest paths *to* many targets: a compiled reverse Dijkstra with scipy's exact results.

:func:`reverse_dijkstra` gives, for each target ``t``, the cost of a cheapest path from every node
to ``t`` and the node's successor on it. That is Dijkstra from ``t`` on the reversed graph; scipy's
``dijkstra(graph.T, indices=targets, return_predecessors=True)`` computes it, one target after
another, and this module's kernel computes the same numbers, bit for bit, with less work:

* scipy (1.15 and later) keeps a lazy heap of ``(-distance, node)`` pairs in a C++
  ``priority_queue`` (a max-heap), so nodes are settled by distance, **ties by the larger node
  id**, and a node's predecessor is replaced only on a strictly smaller distance
  (``dist[v] > dist[u] + cost``). All pairs in the queue are distinct, so any exact priority queue
  with that order settles the same nodes in the same order with the same sums.
* The kernel uses an indexed binary heap with decrease-key (one entry per node instead of one per
  improvement, about a third as many), the same order and the same strict comparison, so
  distances and predecessors are scipy's, ties included; the order of a node's edges does not
  matter (each neighbour is offered once per settled node). ``tests/sim/test_shortest.py`` checks
  it against scipy.
* Targets are independent: rows are split over up to :data:`MAX_THREADS` threads (the kernel
  releases the GIL), which changes nothing in the results.

Small problems (fewer than :data:`KERNEL_MIN_WORK` target x edge steps) and runs without numba
(``EDLC_NO_JIT=1``) call scipy directly. The threshold is low enough that a paper-scale plan (11
targets on about 4,000 edges) takes the kernel: there scipy's per-call work (a transposed copy of
the matrix, its index checks) cost more than the search (1.1 ms a plan against 0.6 ms measured),
and ``dp-black`` plans 2,500 times a run. The reversed graph is built by a compiled counting sort
and the targets' round-trip hops (:func:`round_trip_hops`) by a compiled loop, for the same reason.
The last kernel result is kept: asked again for the same graph object (graphs are immutable) and
targets, e.g. by a DP teacher that received no samples or by teachers sharing one map,
:func:`reverse_dijkstra` returns copies of it. Only ``+`` and comparisons touch the costs (the same
bits on every CPU).
"""

from __future__ import annotations

import itertools
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from edlc._jit import JIT, announce_compile, njit
from edlc.sim.graph import NavGraph

__all__ = ["KERNEL_MIN_WORK", "MAX_THREADS", "reverse_dijkstra", "round_trip_hops"]

KERNEL_MIN_WORK = 20_000
"""Targets x edges from which the compiled kernel is used (below: scipy, no compile)."""

MAX_THREADS = 4
"""Most threads the kernel's rows are split over (at most ``os.cpu_count()``)."""

_ROWS_PER_THREAD = 16  # fewer rows than this per thread: not worth a thread

_last: tuple[NavGraph, bytes, np.ndarray, np.ndarray] | None = None
"""The last kernel result: (graph, targets as bytes, dist, pred); callers get copies."""


def reverse_dijkstra(
    graph: NavGraph, targets: np.ndarray, *, use_kernel: bool | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Cheapest costs to each target and the successor toward it, from every node.

    Args:
        graph: The graph (costs >= 0).
        targets: int ``(K,)`` target node ids.
        use_kernel: Force the compiled kernel (True) or scipy (False); ``None``: by size.

    Returns:
        ``(dist, pred)``: float64 ``(K, n)`` costs (``inf``: no path; 0 at the target) and int32
        ``(K, n)`` successors (-1: no path, and at the target itself), as scipy computes them.
    """
    targets = np.asarray(targets, dtype=np.int64).reshape(-1)
    if use_kernel is None:
        use_kernel = targets.size * max(graph.n_edges, 1) >= KERNEL_MIN_WORK
    if not (use_kernel and JIT):
        return _scipy(graph, targets)
    global _last
    last = _last  # one tuple, replaced whole: safe to read from any thread
    if last is not None and last[0] is graph and last[1] == targets.tobytes():
        return last[2].copy(), last[3].copy()
    dist, pred = _kernel(graph, targets)
    _last = (graph, targets.tobytes(), dist.copy(), pred.copy())
    return dist, pred


def _kernel(graph: NavGraph, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The compiled Dijkstra, rows split over threads."""
    k, n = targets.size, graph.n_nodes
    indptr, tails, costs = _reversed(graph)
    dist = np.empty((k, n), dtype=np.float64)
    pred = np.empty((k, n), dtype=np.int32)
    announce_compile(_dijkstra_rows, "the planner's shortest-path kernel")
    bounds = _row_chunks(k)

    def rows(a: int, b: int) -> None:
        heap, key, pos = np.empty(n, np.int32), np.empty(n), np.empty(n, np.int32)
        _dijkstra_rows(indptr, tails, costs, targets[a:b], dist[a:b], pred[a:b], heap, key, pos)

    if len(bounds) == 1:
        rows(*bounds[0])
    else:
        with ThreadPoolExecutor(len(bounds)) as pool:
            for done in [pool.submit(rows, a, b) for a, b in bounds]:
                done.result()
    return dist, pred


def _scipy(graph: NavGraph, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dijkstra by scipy on the transposed graph (predecessors -9999 mapped to -1)."""
    from scipy.sparse.csgraph import dijkstra

    n = graph.n_nodes
    if targets.size == 0:
        return np.zeros((0, n)), np.zeros((0, n), np.int32)
    reverse = graph.to_scipy().T.tocsr()
    dist, pred = dijkstra(reverse, directed=True, indices=targets, return_predecessors=True)
    pred = np.atleast_2d(pred)
    return np.atleast_2d(dist), np.where(pred < 0, -1, pred).astype(np.int32)


def _reversed(graph: NavGraph) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reversed graph in CSR form: for each node, the tails and costs of its in-edges.

    In-edges in edge order (a stable counting sort by head; compiled, one pass over the edges).
    """
    n, m = graph.n_nodes, graph.n_edges
    indptr = np.zeros(n + 1, dtype=np.int64)
    tails = np.empty(m, dtype=np.int32)
    costs = np.empty(m, dtype=np.float64)
    fill = np.empty(n, dtype=np.int64)
    _reverse_csr(graph.indptr, graph.indices, graph.cost, indptr, tails, costs, fill)
    return indptr, tails, costs


@njit
def _reverse_csr(indptr, indices, cost, rindptr, tails, rcosts, fill):
    """The reversed CSR of ``(indptr, indices, cost)`` into ``rindptr``, ``tails``, ``rcosts``.

    ``rindptr`` comes zeroed (``n + 1`` entries); ``fill`` is ``(n,)`` scratch.
    """
    n = indptr.shape[0] - 1
    for e in range(indices.shape[0]):
        rindptr[indices[e] + 1] += 1
    for v in range(n):
        rindptr[v + 1] += rindptr[v]
        fill[v] = rindptr[v]
    for u in range(n):
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            i = fill[v]
            fill[v] = i + 1
            tails[i] = u
            rcosts[i] = cost[e]
    return 0


def round_trip_hops(
    graph: NavGraph, targets: np.ndarray, dist: np.ndarray, next_hop: np.ndarray
) -> None:
    """Set ``next_hop[k, targets[k]]`` to the best round-trip neighbour of each target, in place.

    That is the out-neighbour ``w`` of ``t`` minimising ``cost(t, w) + dist[k, w]``, the first in
    edge order on ties (``np.argmin``), -1 if no round trip exists (see :mod:`edlc.teachers.plan`).
    Compiled when numba is in use, else a loop over the targets with numpy.
    """
    targets = np.asarray(targets, dtype=np.int64).reshape(-1)
    if JIT:
        _round_trip_rows(graph.indptr, graph.indices, graph.cost, targets, dist, next_hop)
        return
    for k, t in enumerate(targets.tolist()):
        lo, hi = graph.indptr[t], graph.indptr[t + 1]
        if hi > lo:
            around = graph.cost[lo:hi] + dist[k, graph.indices[lo:hi]]
            best = int(np.argmin(around))
            next_hop[k, t] = graph.indices[lo + best] if np.isfinite(around[best]) else -1
        else:
            next_hop[k, t] = -1


@njit
def _round_trip_rows(indptr, indices, cost, targets, dist, next_hop):
    """:func:`round_trip_hops` compiled: the first strict minimum of ``cost + dist`` per target."""
    for k in range(targets.shape[0]):
        t = targets[k]
        best = -1
        best_value = np.inf
        for e in range(indptr[t], indptr[t + 1]):
            value = cost[e] + dist[k, indices[e]]
            if value < best_value:
                best_value = value
                best = indices[e]
        next_hop[k, t] = best
    return 0


def _row_chunks(k: int) -> list[tuple[int, int]]:
    """Contiguous row ranges, one per thread."""
    threads = max(1, min(MAX_THREADS, os.cpu_count() or 1, k // _ROWS_PER_THREAD))
    cuts = [k * i // threads for i in range(threads + 1)]
    return [(a, b) for a, b in itertools.pairwise(cuts) if b > a]


@njit
def _dijkstra_rows(indptr, tails, costs, targets, dist, pred, heap, key, pos):
    """Dijkstra from each of ``targets`` into the rows of ``dist`` and ``pred`` (see module doc).

    Scratch arrays of ``n`` entries: ``heap`` (int32) a binary heap of node ids, smallest
    ``(dist, -node)`` first, ``key`` (float64) their distances alongside (one load less per
    comparison), ``pos`` (int32) each node's slot in the heap (-1: not reached, -2: settled). The
    sift loops are written out (calls to compiled helpers cost a third more).
    """
    n = indptr.shape[0] - 1
    for k in range(targets.shape[0]):
        d = dist[k]
        p = pred[k]
        for u in range(n):
            d[u] = np.inf
            p[u] = -1
            pos[u] = -1
        s = targets[k]
        d[s] = 0.0
        heap[0] = s
        key[0] = 0.0
        pos[s] = 0
        size = 1
        while size > 0:
            u = heap[0]  # settle the first node; move the last entry down from the root
            pos[u] = -2
            size -= 1
            if size > 0:
                x = heap[size]
                dx = key[size]
                i = 0
                while True:
                    c = 2 * i + 1
                    if c >= size:
                        break
                    dc = key[c]
                    if c + 1 < size:
                        d2 = key[c + 1]
                        if d2 < dc or (d2 == dc and heap[c + 1] > heap[c]):
                            c += 1
                            dc = d2
                    hc = heap[c]
                    if dc < dx or (dc == dx and hc > x):
                        heap[i] = hc
                        key[i] = dc
                        pos[hc] = i
                        i = c
                    else:
                        break
                heap[i] = x
                key[i] = dx
                pos[x] = i
            du = d[u]
            for e in range(indptr[u], indptr[u + 1]):
                v = tails[e]
                offer = du + costs[e]
                if d[v] > offer:  # strictly better, as scipy: the first settled offer stays
                    d[v] = offer
                    p[v] = u
                    i = pos[v]
                    if i < 0:  # newly reached (a settled node never improves: costs >= 0)
                        i = size
                        size += 1
                    while i > 0:  # move v up to its place
                        parent = (i - 1) >> 1
                        dp = key[parent]
                        hp = heap[parent]
                        if offer < dp or (offer == dp and v > hp):
                            heap[i] = hp
                            key[i] = dp
                            pos[hp] = i
                            i = parent
                        else:
                            break
                    heap[i] = v
                    key[i] = offer
                    pos[v] = i
    return 0
