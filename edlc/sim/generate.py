"""Random rescue-world graphs, damage to them and corrupted teacher maps.

Re-implements, vectorized, the graph functions of the original experiment (``hoelzl/Xbt.lua``,
``src/xbt/graph.lua``: ``generate_graph``, ``make_short_edge_generator``, ``copy_badly``; see
``docs/original-experiment.md``):

* :func:`generate_graph`: integer coordinates uniform in ``[0, size]^2``; start from every pair
  at most ``slack`` times the largest nearest-neighbour distance apart; then
  ``damage(p_delete=0.9, p_add=0.1, noise 0, reconnect)``. Node 0 is home, nodes
  ``1..max(2, n // 20)`` are victim sites.
* :func:`damage` (the original ``copy_badly``): works on undirected pairs ``i < j`` (a pair exists
  when edge ``i -> j`` exists); deletes each existing pair with ``p_delete``, perturbs the costs of
  the survivors with additive noise ``N(0, sigma)`` (``noise_mode="relative"`` multiplies by
  ``1 + N(0, sigma)`` instead), adds each pair that did not exist with ``p_add`` at Euclidean cost,
  and with ``reconnect`` adds the direct edge for *every* pair that is then mutually unreachable.
  The result is symmetric.
* :func:`teacher_map`: ``damage(missing=0.10, extra=0.05, noise diameter/50, no reconnect)``.

Per-node density (not in the original): the paper adds each absent pair with ``p_add``, so the
edges grow with ``n^2`` (20 out-edges per node at 200 nodes, 1,000 at 10,000). Given a mean
degree instead (``generate_graph(degree=20)``, ``damage(add_degree=...)``,
``teacher_map(extra_degree=...)``), the same steps run in ``O(n * degree)``:

* the added pairs are ``round(degree * n / 2)`` distinct absent pairs drawn uniformly
  (:func:`_sample_absent_pairs`: integer draws, rejection of present and repeated pairs), i.e. the
  paper's ``p_add`` scaled to ``degree / (n - 1)`` with a fixed count; the generator counts the
  surviving short pairs towards its target, so the mean (out-)degree is ``degree`` before
  reconnection (at 200 nodes ``degree = 20`` gives the paper's ``p_add = 0.1`` world, in law);
* ``reconnect`` joins every other connected component to the largest by its one shortest pair
  (:func:`_bridge_pairs`) instead of by all pairs across (which is ``O(n^2)`` for one stray node).

Without these options the functions draw exactly the numbers they always drew.

Costs never drop below ``min_cost`` (the original let noisy rewards turn positive; Dijkstra needs
non-negative costs). All randomness comes from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from edlc import portable_math
from edlc.sim.graph import GraphError, NavGraph

__all__ = [
    "MIN_COST",
    "NoiseMode",
    "damage",
    "default_sites",
    "generate_graph",
    "maxmin_distance",
    "teacher_map",
]

MIN_COST = 1e-3
"""Smallest edge cost that generation, damage and noise produce."""

NoiseMode = Literal["absolute", "relative"]

_BLOCK = 1 << 22  # random draws per block when sampling over all pairs


def default_sites(n: int) -> int:
    """Number of victim sites the original used for ``n`` nodes: ``max(2, n // 20)``."""
    return max(2, n // 20)


def maxmin_distance(coords: np.ndarray) -> float:
    """Largest distance from any node to its nearest *distinct-position* neighbour.

    Nodes sharing a position are ignored for each other, as in the original. Returns ``inf`` when
    fewer than two distinct positions exist.
    """
    from scipy.spatial import cKDTree

    n = len(coords)
    if n < 2 or len(np.unique(coords, axis=0)) < 2:
        return float("inf")
    tree = cKDTree(coords)
    k = min(n, 8)
    while True:
        dist, _ = tree.query(coords, k=k)
        dist = np.where(dist > 0, dist, np.inf)
        nearest = dist.min(axis=1)
        if np.all(np.isfinite(nearest)) or k == n:
            return float(nearest[np.isfinite(nearest)].max())
        k = min(n, 4 * k)


def _pair_keys(i: np.ndarray, j: np.ndarray, n: int) -> np.ndarray:
    return i.astype(np.int64) * n + j.astype(np.int64)


def _absent_pairs(
    n: int, existing: np.ndarray, p: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Draw each pair ``i < j`` whose key is not in sorted ``existing`` with probability ``p``.

    Draws one uniform per cell of the ``n x n`` matrix, row block by row block (the stream is the
    same for any block size), and keeps the upper-triangle cells that are not existing pairs.
    """
    if p <= 0 or n < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    rows = max(1, _BLOCK // n)
    out_i, out_j = [], []
    cols = np.arange(n)
    for a in range(0, n, rows):
        b = min(n, a + rows)
        u = rng.random((b - a, n))
        hit = (u < p) & (cols[None, :] > np.arange(a, b)[:, None])
        ii, jj = np.nonzero(hit)
        out_i.append(ii + a)
        out_j.append(jj)
    i = np.concatenate(out_i).astype(np.int64)
    j = np.concatenate(out_j).astype(np.int64)
    if existing.size:
        pos = np.minimum(np.searchsorted(existing, _pair_keys(i, j, n)), existing.size - 1)
        fresh = existing[pos] != _pair_keys(i, j, n)
        i, j = i[fresh], j[fresh]
    return i, j


def _cross_component_pairs(n: int, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All pairs ``a < b`` in different connected components of the undirected graph (i, j)."""
    import scipy.sparse
    from scipy.sparse.csgraph import connected_components

    adj = scipy.sparse.coo_matrix((np.ones(i.size), (i, j)), shape=(n, n)).tocsr()
    n_comp, labels = connected_components(adj, directed=False)
    if n_comp <= 1:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    members = [np.flatnonzero(labels == c) for c in range(n_comp)]
    out_a, out_b = [], []
    for c in range(n_comp):
        for d in range(c + 1, n_comp):
            grid_a, grid_b = np.meshgrid(members[c], members[d], indexing="ij")
            a, b = grid_a.ravel(), grid_b.ravel()
            out_a.append(np.minimum(a, b))
            out_b.append(np.maximum(a, b))
    return np.concatenate(out_a).astype(np.int64), np.concatenate(out_b).astype(np.int64)


def _symmetric(
    graph_like: NavGraph | tuple[np.ndarray, int, np.ndarray],
    i: np.ndarray,
    j: np.ndarray,
    cost: np.ndarray,
) -> NavGraph:
    if isinstance(graph_like, NavGraph):
        coords, home, sites = graph_like.coords, graph_like.home, graph_like.sites
    else:
        coords, home, sites = graph_like
    return NavGraph.from_edges(
        np.concatenate([i, j]),
        np.concatenate([j, i]),
        np.concatenate([cost, cost]),
        coords,
        home,
        sites,
    )


def _edit_pairs(
    coords: np.ndarray,
    i: np.ndarray,
    j: np.ndarray,
    cost: np.ndarray,
    rng: np.random.Generator,
    p_delete: float,
    p_add: float,
    cost_noise: float,
    noise_mode: NoiseMode,
    reconnect: bool,
    min_cost: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The core of ``copy_badly`` on undirected pairs ``i < j`` (sorted by key)."""
    n = len(coords)
    existing = _pair_keys(i, j, n)
    ki, kj, kc = _keep_and_perturb(i, j, cost, rng, p_delete, cost_noise, noise_mode)
    ai, aj = _absent_pairs(n, existing, p_add, rng)
    ni, nj = np.concatenate([ki, ai]), np.concatenate([kj, aj])
    nc = np.concatenate([kc, _lengths(coords, ai, aj)])
    if reconnect and n > 1:
        ri, rj = _cross_component_pairs(n, ni, nj)
        ni, nj = np.concatenate([ni, ri]), np.concatenate([nj, rj])
        nc = np.concatenate([nc, _lengths(coords, ri, rj)])
    return ni, nj, np.maximum(nc, min_cost)


def _keep_and_perturb(
    i: np.ndarray,
    j: np.ndarray,
    cost: np.ndarray,
    rng: np.random.Generator,
    p_delete: float,
    cost_noise: float,
    noise_mode: NoiseMode,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Delete each pair with ``p_delete`` (a uniform per pair), then add noise to the survivors."""
    keep = rng.random(i.size) >= p_delete
    ki, kj, kc = i[keep], j[keep], cost[keep]
    if cost_noise > 0 and kc.size:
        noise = cost_noise * portable_math.standard_normal(rng, kc.size)
        kc = kc * (1.0 + noise) if noise_mode == "relative" else kc + noise
    return ki, kj, kc


def _pairs_for_degree(n: int, degree: float) -> int:
    """Undirected pairs giving ``n`` nodes the mean degree ``degree``: ``round(degree n / 2)``."""
    return round(degree * n / 2)


def _add_per_node(
    coords: np.ndarray,
    existing: np.ndarray,
    ki: np.ndarray,
    kj: np.ndarray,
    kc: np.ndarray,
    pairs: int,
    rng: np.random.Generator,
    reconnect: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Add ``pairs`` absent pairs at Euclidean cost, then bridge the components if asked.

    ``existing`` (sorted keys) are the pairs before deletion: as in the original, a deleted pair is
    not added back. Returns the new pairs ``i < j`` and their costs (not floored).
    """
    n = len(coords)
    ai, aj = _sample_absent_pairs(n, existing, pairs, rng)
    ni, nj = np.concatenate([ki, ai]), np.concatenate([kj, aj])
    nc = np.concatenate([kc, _lengths(coords, ai, aj)])
    if reconnect and n > 1:
        ri, rj = _bridge_pairs(coords, ni, nj)
        ni, nj = np.concatenate([ni, ri]), np.concatenate([nj, rj])
        nc = np.concatenate([nc, _lengths(coords, ri, rj)])
    return ni, nj, nc


def _sample_absent_pairs(
    n: int, existing: np.ndarray, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` distinct pairs ``i < j`` not in sorted ``existing``, uniformly, sorted by key.

    Draws integer pairs in batches and keeps the first occurrence of each new absent pair in draw
    order (``O(count)`` work when absent pairs are plenty). When they are not (``count`` at least
    half of them: small graphs only, since ``count`` is ``O(n * degree)``), takes a random
    permutation of all of them instead. ``count`` is capped at the number of absent pairs.
    """
    available = n * (n - 1) // 2 - existing.size
    count = min(int(count), available)
    if count <= 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if 2 * count >= available:
        i, j = np.triu_indices(n, k=1)
        keys = _pair_keys(i, j, n)
        keys = keys[~_sorted_member(existing, keys)]
        chosen = np.sort(keys[rng.permutation(keys.size)[:count]])
    else:
        chosen = np.zeros(0, np.int64)
        while chosen.size < count:
            need = count - chosen.size
            a = rng.integers(0, n, size=need + need // 8 + 16)
            b = rng.integers(0, n - 1, size=a.size)
            b = b + (b >= a)  # uniform over the other n - 1 nodes
            keys = _pair_keys(np.minimum(a, b), np.maximum(a, b), n)
            keys = np.concatenate([chosen, keys[~_sorted_member(existing, keys)]])
            _, first = np.unique(keys, return_index=True)
            chosen = keys[np.sort(first)][:count]
        chosen = np.sort(chosen)
    return chosen // n, chosen % n


def _sorted_member(sorted_keys: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Whether each of ``keys`` is in ``sorted_keys`` (ascending)."""
    if sorted_keys.size == 0:
        return np.zeros(keys.size, bool)
    pos = np.minimum(np.searchsorted(sorted_keys, keys), sorted_keys.size - 1)
    return sorted_keys[pos] == keys


def _bridge_pairs(
    coords: np.ndarray, i: np.ndarray, j: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One pair per connected component joining it to the largest component: its shortest pair.

    Components are those of the undirected graph (i, j); the largest is the one with most nodes
    (ties: the lowest label of scipy's ``connected_components``). For each other component, every
    node's nearest node of the largest (``cKDTree``) is a candidate; the shortest candidate wins
    (ties: lowest node ids). Returns pairs ``a < b``.
    """
    import scipy.sparse
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(coords)
    adj = scipy.sparse.coo_matrix((np.ones(i.size), (i, j)), shape=(n, n)).tocsr()
    n_comp, labels = connected_components(adj, directed=False)
    if n_comp <= 1:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    main = int(np.argmax(np.bincount(labels, minlength=n_comp)))
    inside = np.flatnonzero(labels == main)
    stray = np.flatnonzero(labels != main)
    _, nearest = cKDTree(coords[inside]).query(coords[stray], k=1)
    partner = inside[np.asarray(nearest, dtype=np.int64)]
    length = _lengths(coords, stray, partner)
    order = np.lexsort((partner, stray, length, labels[stray]))  # by component, then shortest
    comp = labels[stray][order]
    first = order[np.concatenate([[True], comp[1:] != comp[:-1]])]
    a, b = stray[first], partner[first]
    return np.minimum(a, b).astype(np.int64), np.maximum(a, b).astype(np.int64)


def _lengths(coords: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    d = coords[i] - coords[j]
    return portable_math.hypot_array(d[:, 0], d[:, 1])


def generate_graph(
    n: int,
    rng: np.random.Generator,
    *,
    size: int = 500,
    slack: float = 1.0,
    p_delete: float = 0.9,
    p_add: float = 0.1,
    n_sites: int | None = None,
    reconnect: bool = True,
    min_cost: float = MIN_COST,
    degree: float | None = None,
) -> NavGraph:
    """Generate a rescue-world navigation graph as the original experiment did.

    Args:
        n: Number of nodes (>= 2).
        rng: Source of all randomness.
        size: Coordinates are integers uniform in ``[0, size]`` (both ends included).
        slack: Initial edges join pairs at most ``slack * maxmin_distance`` apart.
        p_delete: Probability to delete each initial (short) pair.
        p_add: Probability to add each other pair.
        n_sites: Victim sites (nodes ``1..n_sites``); default ``max(2, n // 20)``.
        reconnect: Add the direct edge for every pair left mutually unreachable.
        min_cost: Floor for edge costs (zero-length edges between coincident nodes).
        degree: Mean out-degree to reach instead of ``p_add`` (``O(n * degree)``; see the module
            docstring); ``None``: the original's ``p_add`` over all pairs.

    Returns:
        A symmetric graph (cost = Euclidean length), home 0, sites ``1..n_sites``.

    Raises:
        GraphError: If ``n`` is too small for the sites or a parameter is out of range.
    """
    n_sites = default_sites(n) if n_sites is None else int(n_sites)
    if n < 2 or n_sites < 0 or n_sites >= n:
        raise GraphError(f"need n >= 2 nodes and 0 <= sites < n (n={n}, sites={n_sites})")
    _check_p(p_delete=p_delete, p_add=p_add)
    if size <= 0 or slack <= 0:
        raise GraphError("size and slack must be > 0")
    _check_degree(degree=degree)
    coords = rng.integers(0, int(size) + 1, size=(n, 2)).astype(np.float64)
    i, j = _short_pairs(coords, slack)
    sites = np.arange(1, n_sites + 1, dtype=np.int32)
    cost = _lengths(coords, i, j)
    if degree is None:
        ni, nj, nc = _edit_pairs(
            coords, i, j, cost, rng, p_delete, p_add, 0.0, "absolute", reconnect, min_cost
        )
    else:
        ki, kj, kc = _keep_and_perturb(i, j, cost, rng, p_delete, 0.0, "absolute")
        pairs = _pairs_for_degree(n, degree) - ki.size  # the survivors count towards the degree
        ni, nj, nc = _add_per_node(coords, _pair_keys(i, j, n), ki, kj, kc, pairs, rng, reconnect)
        nc = np.maximum(nc, min_cost)
    return _symmetric((coords, 0, sites), ni, nj, nc)


def _short_pairs(coords: np.ndarray, slack: float) -> tuple[np.ndarray, np.ndarray]:
    """All pairs ``i < j`` (sorted) with distance ``<= slack * maxmin_distance``."""
    from scipy.spatial import cKDTree

    limit = maxmin_distance(coords) * slack
    n = len(coords)
    if not np.isfinite(limit):
        i, j = np.triu_indices(n, k=1)
        return i.astype(np.int64), j.astype(np.int64)
    pairs = cKDTree(coords).query_pairs(limit * (1 + 1e-9) + 1e-9, output_type="ndarray")
    i, j = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
    d = coords[i] - coords[j]
    ok = (d * d).sum(axis=1) <= limit * limit * (1 + 1e-12)
    i, j = np.minimum(i[ok], j[ok]), np.maximum(i[ok], j[ok])
    order = np.argsort(_pair_keys(i, j, n))
    return i[order], j[order]


def _check_p(**probs: float) -> None:
    for name, p in probs.items():
        if not 0.0 <= p <= 1.0:
            raise GraphError(f"{name} must be in [0, 1], got {p}")


def _check_degree(**degrees: float | None) -> None:
    for name, d in degrees.items():
        if d is not None and not (np.isfinite(d) and d >= 0):
            raise GraphError(f"{name} must be finite and >= 0, got {d}")


def damage(
    graph: NavGraph,
    rng: np.random.Generator,
    p_delete: float,
    p_add: float,
    cost_noise: float = 0.0,
    *,
    reconnect: bool = True,
    noise_mode: NoiseMode = "absolute",
    min_cost: float = MIN_COST,
    add_degree: float | None = None,
) -> NavGraph:
    """Damage a graph as the original ``copy_badly`` did (see the module docstring).

    Args:
        graph: The graph to damage (expected symmetric; pair ``i < j`` exists iff ``i -> j`` does
            and takes that edge's cost).
        rng: Source of all randomness.
        p_delete: Probability to delete each existing pair (both directions).
        p_add: Probability to add each pair that did not exist, at Euclidean cost.
        cost_noise: Standard deviation of the cost noise on surviving pairs (0: none).
        reconnect: Add the direct edge for every pair that is then mutually unreachable.
        noise_mode: ``"absolute"`` (original): ``cost + N(0, sigma)``; ``"relative"``:
            ``cost * (1 + N(0, sigma))``.
        min_cost: Floor for costs after noise.
        add_degree: Instead of ``p_add``: add ``round(add_degree * n / 2)`` absent pairs, raising
            the mean degree by ``add_degree`` (``O(n * add_degree)``; bridging reconnection).

    Returns:
        A new symmetric graph with the same nodes, home and sites.
    """
    _check_p(p_delete=p_delete, p_add=p_add)
    _check_degree(add_degree=add_degree)
    if cost_noise < 0:
        raise GraphError(f"cost_noise must be >= 0, got {cost_noise}")
    if noise_mode not in ("absolute", "relative"):
        raise GraphError(f"noise_mode must be 'absolute' or 'relative', got {noise_mode!r}")
    src, dst = graph.src.astype(np.int64), graph.dst.astype(np.int64)
    upper = src < dst
    i, j, cost = src[upper], dst[upper], graph.cost[upper]
    if add_degree is None:
        ni, nj, nc = _edit_pairs(
            graph.coords,
            i,
            j,
            cost,
            rng,
            p_delete,
            p_add,
            cost_noise,
            noise_mode,
            reconnect,
            min_cost,
        )
    else:
        ki, kj, kc = _keep_and_perturb(i, j, cost, rng, p_delete, cost_noise, noise_mode)
        pairs = _pairs_for_degree(graph.n_nodes, add_degree)
        existing = _pair_keys(i, j, graph.n_nodes)
        ni, nj, nc = _add_per_node(graph.coords, existing, ki, kj, kc, pairs, rng, reconnect)
        nc = np.maximum(nc, min_cost)
    return _symmetric(graph, ni, nj, nc)


def teacher_map(
    graph: NavGraph,
    rng: np.random.Generator,
    missing: float = 0.10,
    extra: float = 0.05,
    cost_noise: float | None = None,
    *,
    reconnect: bool = False,
    noise_mode: NoiseMode = "absolute",
    min_cost: float = MIN_COST,
    extra_degree: float | None = None,
) -> NavGraph:
    """A teacher's imperfect map of ``graph`` (the original ``copy_badly`` with its defaults).

    Args:
        graph: The real graph.
        rng: Source of all randomness.
        missing: Probability that a real pair is missing from the map.
        extra: Probability that an absent pair appears in the map (at Euclidean cost).
        cost_noise: Standard deviation of the cost noise; ``None`` = ``graph.diameter() / 50``.
        reconnect: Reconnect unreachable pairs (the original did not for teacher maps).
        noise_mode: See :func:`damage`.
        min_cost: Floor for costs after noise.
        extra_degree: Instead of ``extra``: phantom edges per node, ``round(extra_degree * n / 2)``
            absent pairs (``O(n * extra_degree)``).

    Returns:
        The corrupted map (symmetric, same nodes, home and sites).
    """
    sigma = graph.diameter() / 50.0 if cost_noise is None else cost_noise
    return damage(
        graph,
        rng,
        missing,
        extra,
        sigma,
        reconnect=reconnect,
        noise_mode=noise_mode,
        min_cost=min_cost,
        add_degree=extra_degree,
    )
