"""Tracing hooks: every node visit of a real tick, as ``(agent, node_id, status, reward)``.

A node *visit* is one tick of one node for one agent; its record is emitted when the node's tick
returns (so a parent's record follows its children's: post-order). The template child of an
external/q choice is visited once per candidate tried. Virtual ticks (plan ranking) are not traced.

A *halt record* ``(agent, node_id, INACTIVE, 0.0)`` (the one status no visit has) says that a
sequence or choice with ``memory=False`` halted ``node_id``, its child that was RUNNING on the
previous tick and was not reached this tick (the child's whole subtree is reset; one record names
it). It comes after the record of the child that stopped the composite and before the
composite's own. Halts by ``when``, ``parallel`` and ``timeout`` are not traced.

* The reference interpreter calls ``tracer.record(agent, node_id, status, reward)`` per visit.
* The batched evaluator calls ``tracer.record_batch(node_id, agents, status, reward)`` once per
  node call, with arrays (copies the tracer may keep) aligned with ``agents``. A tracer that only
  has ``record`` is adapted (the batch is expanded agent by agent).

When no tracer is given, the engines compile an untraced tree: tracing costs nothing when off.

The two engines visit the nodes of any one agent in the same order, but interleave agents
differently (the reference runs agent 0's whole tick, then agent 1's; the batched evaluator runs
one node for all agents). :meth:`ListTracer.by_agent` (a stable sort by agent) gives the same list
from both.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from edlc.xbt.nodes import Status

__all__ = ["BatchTracer", "ListTracer", "TraceRecord", "Tracer", "as_batch_tracer"]


class TraceRecord(NamedTuple):
    """One node visit."""

    agent: int
    node_id: str
    status: Status
    reward: float


@runtime_checkable
class Tracer(Protocol):
    """Receives one record per node visit (reference interpreter)."""

    def record(self, agent: int, node_id: str, status: Status, reward: float) -> None:
        """Record one visit."""
        ...


@runtime_checkable
class BatchTracer(Protocol):
    """Receives one record per node call of the batched evaluator."""

    def record_batch(
        self, node_id: str, agents: np.ndarray, status: np.ndarray, reward: np.ndarray
    ) -> None:
        """Record that ``agents`` (sorted ``int64``) visited ``node_id`` with these results."""
        ...


class _ExpandBatches:
    """Adapts a per-visit :class:`Tracer` to the batched protocol."""

    def __init__(self, tracer: Tracer) -> None:
        self._record = tracer.record

    def record_batch(
        self, node_id: str, agents: np.ndarray, status: np.ndarray, reward: np.ndarray
    ) -> None:
        record = self._record
        for a, s, r in zip(agents.tolist(), status.tolist(), reward.tolist(), strict=True):
            record(a, node_id, Status(s), r)


def as_batch_tracer(tracer: Tracer | BatchTracer) -> BatchTracer:
    """Return ``tracer`` if it handles batches, else an adapter expanding them per visit."""
    if isinstance(tracer, BatchTracer):
        return tracer
    if isinstance(tracer, Tracer):
        return _ExpandBatches(tracer)
    raise TypeError(f"not a tracer (needs record or record_batch): {type(tracer).__name__}")


class ListTracer:
    """Collects :class:`TraceRecord` s in arrival order; works with both engines.

    Example:
        >>> t = ListTracer()
        >>> t.record(0, "root", Status.SUCCEEDED, 1.0)
        >>> t.records
        [TraceRecord(agent=0, node_id='root', status=<Status.SUCCEEDED: 1>, reward=1.0)]
    """

    def __init__(self) -> None:
        self.records: list[TraceRecord] = []

    def record(self, agent: int, node_id: str, status: Status, reward: float) -> None:
        """Append one visit."""
        self.records.append(TraceRecord(agent, node_id, status, reward))

    def record_batch(
        self, node_id: str, agents: np.ndarray, status: np.ndarray, reward: np.ndarray
    ) -> None:
        """Append one visit per agent of a batched node call."""
        self.records.extend(
            TraceRecord(a, node_id, Status(s), r)
            for a, s, r in zip(agents.tolist(), status.tolist(), reward.tolist(), strict=True)
        )

    def by_agent(self) -> list[TraceRecord]:
        """The records stably sorted by agent: each agent's visits in the order they happened."""
        return sorted(self.records, key=lambda rec: rec.agent)

    def clear(self) -> None:
        """Drop all records."""
        self.records.clear()

    def __len__(self) -> int:
        return len(self.records)
