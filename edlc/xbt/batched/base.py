"""What every batched node builder shares: the kernel type, memory banks, Q-tables, the Builder.

A kernel is ``run(ctx, agents) -> (status int8[k], reward float64[k])`` (a template leaf's also
takes ``args``). Local arrays are indexed by *position* in ``agents``; memory arrays by agent id.
The node modules (:mod:`~edlc.xbt.batched.composites`, :mod:`~edlc.xbt.batched.choice`,
:mod:`~edlc.xbt.batched.decorators`) see the evaluator only through :class:`Builder`, so the
imports form a DAG: base <- leaves <- node modules <- the evaluator.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from edlc.xbt._tree import IndexedTree, LeafRef
from edlc.xbt.errors import XbtError
from edlc.xbt.nodes import Status

__all__ = [
    "FAILED",
    "I64",
    "INACTIVE",
    "RUNNING",
    "SUCCEEDED",
    "Bank",
    "Builder",
    "Halt",
    "Kernel",
    "Mask",
    "QTable",
]

INACTIVE, SUCCEEDED, FAILED, RUNNING = (int(s) for s in Status)
I64 = np.int64

Kernel = Callable[..., tuple[np.ndarray, np.ndarray]]
"""A node's kernel: ``run(ctx, agents) -> (status int8[k], reward float64[k])``."""

Mask = Callable[..., np.ndarray]
"""A condition's caller: ``(ctx, agents[, args]) -> bool[k]``."""

Halt = Callable[[np.ndarray], None]
"""``halt(agents)``: reset one subtree's memory for these agents."""


class Bank:
    """The execution memory of one tree for all agents: per node, arrays indexed by agent.

    Bank 0 is the real memory; bank ``d >= 1`` is scratch memory of plan ranking at depth ``d``.
    Arrays registered with :meth:`array` are reset (to their idle value) by halts.
    """

    def __init__(self, n_agents: int, n_nodes: int) -> None:
        self.n_agents = n_agents
        self.resets: list[list[tuple[np.ndarray, Any]]] = [[] for _ in range(n_nodes)]

    def array(self, i: int, dtype: Any, idle: Any, shape: tuple[int, ...] = ()) -> np.ndarray:
        """A new per-agent array of node ``i``, reset to ``idle`` when the node is halted."""
        arr = np.full((self.n_agents, *shape), idle, dtype=dtype)
        self.resets[i].append((arr, idle))
        return arr

    def halter(self, lo: int, hi: int) -> Halt:
        """``halt(agents)``: reset the memory of nodes ``lo..hi-1`` for these agents."""
        pairs: list[tuple[np.ndarray, Any]] | None = None

        def halt(agents: np.ndarray) -> None:
            nonlocal pairs
            if pairs is None:  # built on first use, when the whole subtree is compiled
                pairs = [p for j in range(lo, hi) for p in self.resets[j]]
            for arr, idle in pairs:
                arr[agents] = idle

        return halt


class QTable:
    """The Q-values of one q_choice for all agents, ``values[agent, key, candidate]``.

    Attributes:
        values: ``float64`` array ``(n_agents, n_keys, n_candidates)``, grown on demand.
        initial: The value of unseen entries.
    """

    def __init__(self, n_agents: int, initial: float, shape: tuple[int, int] = (1, 1)) -> None:
        self.initial = initial
        self.values = np.full((n_agents, max(shape[0], 1), max(shape[1], 1)), initial)

    def ensure(self, node_id: str, keys: np.ndarray, cands: np.ndarray) -> None:
        """Grow the table to hold these keys and candidates; reject negative ones."""
        if not len(keys) or not len(cands):
            return
        if keys.min() < 0 or cands.min() < 0:
            raise XbtError(f"node {node_id}: batched q_choice keys/candidates must be >= 0")
        n, nk, nc = self.values.shape
        need_k, need_c = int(keys.max()) + 1, int(cands.max()) + 1
        if need_k <= nk and need_c <= nc:
            return
        while nk < need_k:
            nk *= 2
        while nc < need_c:
            nc *= 2
        grown = np.full((n, nk, nc), self.initial)
        old = self.values
        grown[:, : old.shape[1], : old.shape[2]] = old
        self.values = grown


class Builder(Protocol):
    """What a node builder needs from the evaluator (:class:`~edlc.xbt.batched.BatchedEvaluator`).

    Attributes:
        indexed: The indexed tree.
        leaves: Resolved leaves per node.
        n_agents: Number of agents (agent ids are ``0..n_agents-1``).
        arange: ``int64`` ``0..n_agents-1`` (positions of a full tick).
        validate: Check the shapes and status values leaves return.
        q_tables: The :class:`QTable` of each q_choice, by node index.
    """

    indexed: IndexedTree
    leaves: list[dict[str, LeafRef]]
    n_agents: int
    arange: np.ndarray
    validate: bool
    q_tables: dict[int, QTable]

    def build(self, i: int, depth: int) -> Kernel:
        """The kernel of node ``i`` at depth ``depth`` (0: real; ``d >= 1``: plan ranking)."""
        ...

    def bank(self, depth: int) -> Bank:
        """The memory bank of a depth."""
        ...

    def buffers(self) -> tuple[np.ndarray, np.ndarray]:
        """Fresh output buffers (status, reward) of length ``n_agents`` for one kernel."""
        ...

    def halter(self, i: int, depth: int, traced: bool = False) -> Halt:
        """``halt(agents)``: reset node ``i``'s subtree in the bank of ``depth``.

        With ``traced`` (depth 0 and a tracer), each halt is also recorded as a batch of halt
        records ``(id of i, agents, INACTIVE, 0.0)`` (see :mod:`edlc.xbt.trace`).
        """
        ...

    def uniforms(self, slot: int, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The two exploration draws of ``agents`` for exploring q_choice ``slot`` this tick."""
        ...
