"""The reference closures of the composites: sequence, choice, parallel and plan.

Sequence and choice resume at a RUNNING child (``memory=True``) or start again from the first child
every tick and halt a RUNNING child no longer reached (``memory=False``, traced as a halt record);
parallel ticks its (unfinished) children and halts the RUNNING ones once the result is decided by
its policy; plan ranks its children by one virtual tick each, then runs them as a choice. See
``docs/xbt-semantics.md``.
"""

from __future__ import annotations

from typing import Any

from edlc.xbt.nodes import Choice, Parallel, Sequence, Status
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
    """Sequence: continue while children succeed; resume at the RUNNING child, or re-tick all."""
    return _ordered(b, i, virtual, go_on=SUCCEEDED)


def choice(b: Builder, i: int, virtual: bool) -> Run:
    """Choice: continue while children fail; resume at the RUNNING child, or re-tick all."""
    return _ordered(b, i, virtual, go_on=FAILED)


def _reactive(b: Builder, i: int, virtual: bool, go_on: Status) -> Run:
    """Memoryless sequence/choice: from the first child every tick; halt a child left behind."""
    kids = children(b, i, virtual)
    halts = [b.halter(c, traced=True) for c in b.tree.children[i]]
    n = len(kids)

    def reactive(state: Any, m: AgentMemory) -> tuple[Status, float]:
        slots = m.slots
        before = slots[i]  # the child RUNNING on the previous tick (0 when idle)
        total = 0.0
        for j in range(n):
            status, reward = kids[j](state, m)
            total += reward
            if status is not go_on:
                if before > j:  # the child that ran is not reached this tick: halt it
                    halts[before](m)
                slots[i] = j if status is RUNNING else 0
                return status, total
        slots[i] = 0
        return go_on, total

    return reactive


def _ordered(b: Builder, i: int, virtual: bool, go_on: Status) -> Run:
    """Sequence (continue while children succeed) or choice (continue while they fail)."""
    node = b.tree.nodes[i]
    assert isinstance(node, Sequence | Choice)
    if not node.memory:
        return _reactive(b, i, virtual, go_on)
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
    """Parallel: tick the children (unfinished ones if synchronised), decide; halt RUNNING ones."""
    node = b.tree.nodes[i]
    assert isinstance(node, Parallel)
    kids = children(b, i, virtual)
    halts = [b.halter(c) for c in b.tree.children[i]]
    n, policy = len(kids), node.policy
    # "all" synchronised and "any" keep finished children's statuses between ticks; the others
    # tick every child every tick ("success_on_one" is decided as soon as any child finishes).
    keep = policy == "any" or (policy == "all" and node.synchronise)

    def decide(statuses: list[Status]) -> Status | None:
        if policy == "any":
            if SUCCEEDED in statuses:
                return SUCCEEDED
            return FAILED if all(s is FAILED for s in statuses) else None
        if FAILED in statuses:
            return FAILED
        if policy == "all":
            return SUCCEEDED if all(s is SUCCEEDED for s in statuses) else None
        return SUCCEEDED if SUCCEEDED in statuses or not statuses else None

    def parallel(state: Any, m: AgentMemory) -> tuple[Status, float]:
        slots = m.slots
        statuses = (slots[i] if keep else None) or [INACTIVE] * n
        total = 0.0
        for j in range(n):
            if statuses[j] is INACTIVE or statuses[j] is RUNNING:
                statuses[j], reward = kids[j](state, m)
                total += reward
        decided = decide(statuses)
        if decided is None:
            slots[i] = statuses if keep else None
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
