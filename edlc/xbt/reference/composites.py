"""The reference closures of the composites: sequence, choice, parallel and plan.

Sequence and choice resume at a RUNNING child; parallel ticks every unfinished child and halts the
RUNNING ones once the result is decided; plan ranks its children by one virtual tick each, then
runs them as a choice. See ``docs/xbt-semantics.md``.
"""

from __future__ import annotations

from typing import Any

from edlc.xbt.nodes import Parallel, Status
from edlc.xbt.reference.base import (
    FAILED,
    INACTIVE,
    RUNNING,
    SUCCEEDED,
    AgentMemory,
    Builder,
    Run,
    children,
)

__all__ = ["choice", "parallel", "plan", "sequence"]


def sequence(b: Builder, i: int, virtual: bool) -> Run:
    """Sequence: continue while children succeed; resume at the RUNNING child."""
    return _ordered(b, i, virtual, go_on=SUCCEEDED)


def choice(b: Builder, i: int, virtual: bool) -> Run:
    """Choice: continue while children fail; resume at the RUNNING child."""
    return _ordered(b, i, virtual, go_on=FAILED)


def _ordered(b: Builder, i: int, virtual: bool, go_on: Status) -> Run:
    """Sequence (continue while children succeed) or choice (continue while they fail)."""
    kids = children(b, i, virtual)
    n = len(kids)

    def ordered(state: Any, m: AgentMemory) -> tuple[Status, float]:
        slots = m.slots
        total = 0.0
        for j in range(slots[i], n):
            status, reward = kids[j](state, m)
            total += reward
            if status is not go_on:
                slots[i] = j if status is RUNNING else 0
                return status, total
        slots[i] = 0
        return go_on, total

    return ordered


def parallel(b: Builder, i: int, virtual: bool) -> Run:
    """Parallel: tick every unfinished child, then decide by policy; halt RUNNING children."""
    node = b.tree.nodes[i]
    assert isinstance(node, Parallel)
    kids = children(b, i, virtual)
    halts = [b.halter(c) for c in b.tree.children[i]]
    n, need_all = len(kids), node.policy == "all"

    def parallel(state: Any, m: AgentMemory) -> tuple[Status, float]:
        slots = m.slots
        statuses = slots[i] or [INACTIVE] * n
        total = 0.0
        for j in range(n):
            if statuses[j] is INACTIVE or statuses[j] is RUNNING:
                statuses[j], reward = kids[j](state, m)
                total += reward
        if need_all:
            decided = (
                FAILED
                if FAILED in statuses
                else SUCCEEDED
                if all(s is SUCCEEDED for s in statuses)
                else None
            )
        else:
            decided = (
                SUCCEEDED
                if SUCCEEDED in statuses
                else FAILED
                if all(s is FAILED for s in statuses)
                else None
            )
        if decided is None:
            slots[i] = statuses
            return RUNNING, total
        for j in range(n):
            if statuses[j] is RUNNING:
                halts[j](m)
        slots[i] = None
        return decided, total

    return parallel


def plan(b: Builder, i: int, virtual: bool) -> Run:
    """Plan: rank the children by one virtual tick each in fresh memory, then a choice."""
    kids = children(b, i, virtual)
    ranking = children(b, i, True)
    n, init = len(kids), b.init

    def plan(state: Any, m: AgentMemory) -> tuple[Status, float]:
        slots = m.slots
        if slots[i] is None:  # rank: each child ticked once in a fresh virtual state
            scores = []
            for run in ranking:
                scratch = AgentMemory(m.agent, list(init), m.q, virtual=True)
                scores.append(run(state.virtual(), scratch)[1])
            order, p = sorted(range(n), key=lambda j: -scores[j]), 0
        else:
            order, p = slots[i]
        total = 0.0
        while p < n:
            status, reward = kids[order[p]](state, m)
            total += reward
            if status is RUNNING:
                slots[i] = (order, p)
                return RUNNING, total
            if status is SUCCEEDED:
                slots[i] = None
                return SUCCEEDED, total
            p += 1
        slots[i] = None
        return FAILED, total

    return plan
