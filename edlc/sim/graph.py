"""The navigation graph: nodes in the plane joined by directed, weighted edges.

A :class:`NavGraph` keeps everything in numpy arrays: node coordinates ``(n, 2)`` and the
directed edges in CSR form (``indptr``, ``indices`` = destination, ``cost``) sorted by
``(src, dst)``. The arrays are read-only; every change (damage, a teacher's model update) builds a
new graph, so a graph handed to many robots or recorded once can never change under them.

networkx and scipy are the construction and I/O formats (:meth:`NavGraph.to_networkx`,
:meth:`NavGraph.to_scipy`); the hot path (robots stepping, plans) uses the arrays directly.
"""

from __future__ import annotations

import contextlib
import hashlib
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from edlc import portable_math
from edlc.errors import EdlcError

if TYPE_CHECKING:  # pragma: no cover - typing only
    import networkx as nx
    import scipy.sparse

__all__ = ["GraphError", "NavGraph"]


class GraphError(EdlcError):
    """A navigation graph was built from inconsistent data (bad node ids, costs, shapes)."""


def _frozen(array: np.ndarray) -> np.ndarray:
    """Return a read-only array; a writeable input is copied so callers cannot alias it."""
    array = np.ascontiguousarray(array)
    if array.flags.writeable:
        array = array.copy()
        array.setflags(write=False)
    return array


class NavGraph:
    """An immutable directed navigation graph with node coordinates, a home and victim sites.

    Build one with :meth:`from_edges` (or :meth:`from_networkx`); the constructor takes the CSR
    arrays as they are and only validates them.

    Attributes:
        coords: ``(n, 2)`` float64 node positions.
        indptr: ``(n + 1,)`` int64 CSR row offsets; the out-edges of ``u`` are
            ``indptr[u]:indptr[u + 1]``.
        indices: ``(m,)`` int32 destination node of each edge (sorted within each row).
        cost: ``(m,)`` float64 cost of each edge (finite, >= 0).
        home: the home node id.
        sites: int32 array of victim-site node ids.
    """

    __slots__ = ("_dense", "_keys", "coords", "cost", "home", "indices", "indptr", "sites")

    DENSE_LIMIT = 1 << 22
    """Graphs with at most this many node pairs get a dense ``(n, n)`` edge-index table (built on
    first use; 16 MiB at the limit), which makes :meth:`edge_index` one gather."""

    def __init__(
        self,
        coords: np.ndarray,
        indptr: np.ndarray,
        indices: np.ndarray,
        cost: np.ndarray,
        home: int = 0,
        sites: np.ndarray | list[int] | tuple[int, ...] = (),
    ) -> None:
        coords = np.asarray(coords, dtype=np.float64)
        if coords.ndim != 2 or coords.shape[1] != 2:
            raise GraphError(f"coords must have shape (n, 2), got {coords.shape}")
        n = coords.shape[0]
        indptr = np.asarray(indptr, dtype=np.int64)
        indices = np.asarray(indices, dtype=np.int32)
        cost = np.asarray(cost, dtype=np.float64)
        if indptr.shape != (n + 1,) or indptr[0] != 0 or np.any(np.diff(indptr) < 0):
            raise GraphError("indptr must be non-decreasing with n + 1 entries starting at 0")
        m = int(indptr[-1])
        if indices.shape != (m,) or cost.shape != (m,):
            raise GraphError(f"indices and cost must have {m} entries")
        if m and (indices.min() < 0 or indices.max() >= n):
            raise GraphError("edge destination out of range")
        if m and (not np.all(np.isfinite(cost)) or cost.min() < 0):
            raise GraphError("edge costs must be finite and >= 0")
        src = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
        keys = src * n + indices
        if m > 1 and np.any(np.diff(keys) <= 0):
            raise GraphError("edges must be sorted by (src, dst) without duplicates")
        if m and np.any(src == indices):
            raise GraphError("self loops are not allowed")
        home = int(home)
        if not 0 <= home < n:
            raise GraphError(f"home node {home} out of range 0..{n - 1}")
        sites = np.asarray(sites, dtype=np.int32).reshape(-1)
        if sites.size and (sites.min() < 0 or sites.max() >= n):
            raise GraphError("victim site out of range")
        self.coords = _frozen(coords)
        self.indptr = _frozen(indptr)
        self.indices = _frozen(indices)
        self.cost = _frozen(cost)
        self.home = home
        self.sites = _frozen(sites)
        self._keys = _frozen(keys)
        self._dense: np.ndarray | None = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_edges(
        cls,
        src: np.ndarray | list[int],
        dst: np.ndarray | list[int],
        cost: np.ndarray | list[float],
        coords: np.ndarray,
        home: int = 0,
        sites: np.ndarray | list[int] | tuple[int, ...] = (),
    ) -> NavGraph:
        """Build a graph from edge arrays in any order.

        Args:
            src: Source node of each edge.
            dst: Destination node of each edge.
            cost: Cost of each edge.
            coords: ``(n, 2)`` node coordinates (``n`` = number of nodes).
            home: Home node id.
            sites: Victim-site node ids.

        Returns:
            The graph with edges sorted by ``(src, dst)``.

        Raises:
            GraphError: On out-of-range ids, duplicate edges, self loops or bad costs.
        """
        coords = np.asarray(coords, dtype=np.float64)
        n = coords.shape[0] if coords.ndim == 2 else 0
        src = np.asarray(src, dtype=np.int64).reshape(-1)
        dst = np.asarray(dst, dtype=np.int64).reshape(-1)
        cost = np.asarray(cost, dtype=np.float64).reshape(-1)
        if not src.shape == dst.shape == cost.shape:
            raise GraphError("src, dst and cost must have the same length")
        if src.size and (min(src.min(), dst.min()) < 0 or max(src.max(), dst.max()) >= n):
            raise GraphError(f"edge endpoint out of range 0..{n - 1}")
        keys = src * n + dst
        if keys.size > 1 and not np.all(keys[1:] > keys[:-1]):
            order = np.argsort(keys, kind="stable")
            keys, src, dst, cost = keys[order], src[order], dst[order], cost[order]
        if keys.size > 1 and np.any(keys[1:] == keys[:-1]):
            dup = int(keys[1:][keys[1:] == keys[:-1]][0])
            raise GraphError(f"duplicate edge {dup // n}->{dup % n}")
        counts = np.bincount(src, minlength=n) if n else np.zeros(0, np.int64)
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls(coords, indptr, dst, cost, home, sites)

    @classmethod
    def from_networkx(cls, graph: nx.DiGraph, weight: str = "cost") -> NavGraph:
        """Build from a networkx graph with nodes ``0..n-1``.

        Node attribute ``pos`` (or ``x`` and ``y``) gives coordinates; graph attributes ``home``
        and ``sites`` are read if present; undirected graphs give both directions.

        Args:
            graph: A networkx (Di)Graph.
            weight: Edge attribute holding the cost.

        Returns:
            The navigation graph.
        """
        n = graph.number_of_nodes()
        if set(graph.nodes) != set(range(n)):
            raise GraphError("networkx graph nodes must be 0..n-1")
        coords = np.zeros((n, 2), dtype=np.float64)
        for node, data in graph.nodes(data=True):
            pos = data.get("pos", (data.get("x", 0.0), data.get("y", 0.0)))
            coords[node] = pos
        edges = [(u, v, d.get(weight, 1.0)) for u, v, d in graph.edges(data=True)]
        if not graph.is_directed():
            edges += [(v, u, c) for u, v, c in edges]
        arr = np.array(edges, dtype=np.float64).reshape(-1, 3)
        return cls.from_edges(
            arr[:, 0].astype(np.int64),
            arr[:, 1].astype(np.int64),
            arr[:, 2],
            coords,
            home=graph.graph.get("home", 0),
            sites=graph.graph.get("sites", ()),
        )

    def replace(
        self,
        *,
        cost: np.ndarray | None = None,
        home: int | None = None,
        sites: np.ndarray | list[int] | None = None,
    ) -> NavGraph:
        """Return a copy with new edge costs (same edges), home or victim sites."""
        return NavGraph(
            self.coords,
            self.indptr,
            self.indices,
            self.cost if cost is None else cost,
            self.home if home is None else home,
            self.sites if sites is None else sites,
        )

    def with_edges(self, src: np.ndarray, dst: np.ndarray, cost: np.ndarray) -> NavGraph:
        """Return a graph with the same nodes, home and sites but the given edges."""
        return NavGraph.from_edges(src, dst, cost, self.coords, self.home, self.sites)

    # ------------------------------------------------------------------ sizes and arrays
    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return int(self.coords.shape[0])

    @property
    def n_edges(self) -> int:
        """Number of directed edges."""
        return int(self.indices.shape[0])

    @property
    def src(self) -> np.ndarray:
        """Source node of each edge (int32, in edge order)."""
        return np.repeat(np.arange(self.n_nodes, dtype=np.int32), np.diff(self.indptr))

    @property
    def dst(self) -> np.ndarray:
        """Destination node of each edge (int32, in edge order)."""
        return self.indices

    @property
    def keys(self) -> np.ndarray:
        """Sorted int64 edge keys ``src * n + dst`` (one per edge, in edge order)."""
        return self._keys

    def out_degree(self) -> np.ndarray:
        """Out-degree of every node (int64)."""
        return np.diff(self.indptr)

    def out_neighbors(self, u: int) -> np.ndarray:
        """Destinations of the out-edges of ``u`` (a read-only view, sorted)."""
        return self.indices[self.indptr[u] : self.indptr[u + 1]]

    def out_costs(self, u: int) -> np.ndarray:
        """Costs of the out-edges of ``u``, aligned with :meth:`out_neighbors`."""
        return self.cost[self.indptr[u] : self.indptr[u + 1]]

    def edge_index(self, u: Any, v: Any) -> Any:
        """Index of edge ``u -> v`` in the edge arrays, or -1 if absent (vectorized).

        Args:
            u: Source node id(s), scalar or array.
            v: Destination node id(s), broadcastable with ``u``.

        Returns:
            int64 array (or Python int for scalar input) of edge indices, -1 where absent.
        """
        u_arr = np.asarray(u, dtype=np.int64)
        v_arr = np.asarray(v, dtype=np.int64)
        n = self.n_nodes
        if n * n <= self.DENSE_LIMIT and u_arr.ndim == 1 and v_arr.shape == u_arr.shape:
            if self._dense is None:
                dense = np.full((n, n), -1, dtype=np.int32)
                dense[self.src, self.indices] = np.arange(self.n_edges, dtype=np.int32)
                dense.setflags(write=False)
                self._dense = dense
            valid = (u_arr >= 0) & (u_arr < n) & (v_arr >= 0) & (v_arr < n)
            if valid.all():
                return self._dense[u_arr, v_arr].astype(np.int64)
            out = np.full(u_arr.shape, -1, np.int64)
            out[valid] = self._dense[u_arr[valid], v_arr[valid]]
            return out
        valid = (u_arr >= 0) & (u_arr < n) & (v_arr >= 0) & (v_arr < n)
        key = np.where(valid, u_arr * n + v_arr, -1)
        pos = np.searchsorted(self._keys, key)
        pos_c = np.minimum(pos, max(self.n_edges - 1, 0))
        found = valid & (pos < self.n_edges)
        if self.n_edges:
            found &= self._keys[pos_c] == key
        out = np.where(found, pos, -1).astype(np.int64)
        return int(out) if out.ndim == 0 else out

    def has_edge(self, u: Any, v: Any) -> Any:
        """Whether edge ``u -> v`` exists (vectorized like :meth:`edge_index`)."""
        idx = np.asarray(self.edge_index(u, v))
        found = idx >= 0
        return bool(found) if found.ndim == 0 else found

    def edge_cost(self, u: Any, v: Any) -> Any:
        """Cost of edge ``u -> v`` (``inf`` where absent; vectorized)."""
        idx = np.asarray(self.edge_index(u, v))
        out = np.where(idx >= 0, self.cost[np.maximum(idx, 0)] if self.n_edges else 0.0, np.inf)
        return float(out) if out.ndim == 0 else out

    def distances(self, u: Any, v: Any) -> np.ndarray:
        """Euclidean distance between nodes ``u`` and ``v`` (vectorized)."""
        d = self.coords[np.asarray(u)] - self.coords[np.asarray(v)]
        return portable_math.hypot_array(d[..., 0], d[..., 1])

    def edge_lengths(self) -> np.ndarray:
        """Euclidean length of every edge, in edge order."""
        return self.distances(self.src, self.dst)

    def diameter(self) -> float:
        """Geometric diameter: the largest distance between any two nodes (not hop count)."""
        pts = np.unique(self.coords, axis=0)
        if len(pts) < 2:
            return 0.0
        if len(pts) > 3:
            from scipy.spatial import ConvexHull, QhullError

            with contextlib.suppress(QhullError):  # collinear points: keep them all
                pts = pts[ConvexHull(pts).vertices]
        from scipy.spatial.distance import pdist

        return float(pdist(pts).max())

    # ------------------------------------------------------------------ properties of the graph
    def is_symmetric(self) -> bool:
        """Whether every edge ``u -> v`` has a reverse edge ``v -> u`` with the same cost."""
        rev = np.asarray(self.edge_index(self.dst, self.src))
        return bool(np.all(rev >= 0) and np.array_equal(self.cost[rev], self.cost))

    def n_strong_components(self) -> int:
        """Number of strongly connected components."""
        from scipy.sparse.csgraph import connected_components

        return int(connected_components(self.to_scipy(), directed=True, connection="strong")[0])

    def is_strongly_connected(self) -> bool:
        """Whether every node can reach every other node."""
        return self.n_nodes <= 1 or self.n_strong_components() == 1

    # ------------------------------------------------------------------ conversions
    def to_scipy(self) -> scipy.sparse.csr_matrix:
        """The weighted adjacency matrix as a scipy ``csr_matrix`` (explicit zeros are edges)."""
        import scipy.sparse

        n = self.n_nodes
        return scipy.sparse.csr_matrix(
            (self.cost, self.indices, self.indptr), shape=(n, n), copy=False
        )

    def to_networkx(self) -> nx.DiGraph:
        """The graph as a networkx ``DiGraph`` (node attr ``pos``, edge attr ``cost``)."""
        import networkx as nx

        g = nx.DiGraph(home=self.home, sites=[int(s) for s in self.sites])
        for i, (x, y) in enumerate(self.coords.tolist()):
            g.add_node(i, pos=(x, y))
        g.add_weighted_edges_from(
            zip(self.src.tolist(), self.dst.tolist(), self.cost.tolist(), strict=True),
            weight="cost",
        )
        return g

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """Flat dict of arrays (``np.savez``-friendly) that :meth:`from_arrays` reads back."""
        return {
            f"{prefix}coords": np.array(self.coords),
            f"{prefix}indptr": np.array(self.indptr),
            f"{prefix}indices": np.array(self.indices),
            f"{prefix}cost": np.array(self.cost),
            f"{prefix}home": np.array(self.home, dtype=np.int64),
            f"{prefix}sites": np.array(self.sites),
        }

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, Any], prefix: str = "") -> NavGraph:
        """Inverse of :meth:`to_arrays`."""
        try:
            return cls(
                arrays[f"{prefix}coords"],
                arrays[f"{prefix}indptr"],
                arrays[f"{prefix}indices"],
                arrays[f"{prefix}cost"],
                int(np.asarray(arrays[f"{prefix}home"])),
                arrays[f"{prefix}sites"],
            )
        except KeyError as exc:
            raise GraphError(f"graph arrays lack {exc.args[0]!r}") from None

    def digest(self) -> str:
        """SHA-256 (hex) over all arrays, home and sites: equal graphs have equal digests."""
        h = hashlib.sha256(b"edlc.NavGraph/1")
        for arr, dtype in (
            (self.coords, "<f8"),
            (self.indptr, "<i8"),
            (self.indices, "<i4"),
            (self.cost, "<f8"),
            (np.array([self.home]), "<i8"),
            (self.sites, "<i4"),
        ):
            data = np.ascontiguousarray(arr, dtype=dtype)
            h.update(np.array(data.shape, dtype="<i8").tobytes())
            h.update(data.tobytes())
        return h.hexdigest()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, NavGraph):
            return NotImplemented
        return (
            self.home == other.home
            and np.array_equal(self.coords, other.coords)
            and np.array_equal(self.indptr, other.indptr)
            and np.array_equal(self.indices, other.indices)
            and np.array_equal(self.cost, other.cost)
            and np.array_equal(self.sites, other.sites)
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"NavGraph(n_nodes={self.n_nodes}, n_edges={self.n_edges}, home={self.home}, "
            f"sites={self.sites.tolist()})"
        )
