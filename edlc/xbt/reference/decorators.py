"""The reference closures of the decorators.

negate, suppress_failure, when, until, repeat, retry, timeout; see ``docs/xbt-semantics.md``.
"""

from __future__ import annotations

from typing import Any

from edlc.xbt.nodes import Repeat, Retry, Status, Timeout
from edlc.xbt.reference.base import (
    FAILED,
    RUNNING,
    SUCCEEDED,
    AgentMemory,
    Builder,
    Run,
    only_child,
)

__all__ = ["negate", "repeat", "retry", "suppress_failure", "timeout", "until", "when"]


def negate(b: Builder, i: int, virtual: bool) -> Run:
    """negate: SUCCEEDED <-> FAILED."""
    child = only_child(b, i, virtual)
    flip = {SUCCEEDED: FAILED, FAILED: SUCCEEDED, RUNNING: RUNNING}

    def negate(state: Any, m: AgentMemory) -> tuple[Status, float]:
        status, reward = child(state, m)
        return flip[status], reward

    return negate


def suppress_failure(b: Builder, i: int, virtual: bool) -> Run:
    """suppress_failure: FAILED -> SUCCEEDED."""
    child = only_child(b, i, virtual)

    def suppress_failure(state: Any, m: AgentMemory) -> tuple[Status, float]:
        status, reward = child(state, m)
        return (SUCCEEDED if status is FAILED else status), reward

    return suppress_failure


def when(b: Builder, i: int, virtual: bool) -> Run:
    """when: tick the child while the guard holds; else FAILED, halting a RUNNING child."""
    child, pred = only_child(b, i, virtual), b.leaves[i]["condition"].fn
    assert pred is not None  # resolve_leaves(need_reference=True)
    halt = b.halter(b.tree.children[i][0])

    def when(state: Any, m: AgentMemory) -> tuple[Status, float]:
        slots = m.slots
        if pred(state):
            status, reward = child(state, m)
            slots[i] = True if status is RUNNING else None
            return status, reward
        if slots[i] is not None:  # the guard turned false while the child ran: halt it
            halt(m)
            slots[i] = None
        return FAILED, 0.0

    return when


def until(b: Builder, i: int, virtual: bool) -> Run:
    """until: after a success, SUCCEEDED if the condition holds, else RUNNING (restart)."""
    child, pred = only_child(b, i, virtual), b.leaves[i]["condition"].fn
    assert pred is not None  # resolve_leaves(need_reference=True)

    def until(state: Any, m: AgentMemory) -> tuple[Status, float]:
        status, reward = child(state, m)
        if status is SUCCEEDED and not pred(state):
            return RUNNING, reward
        return status, reward

    return until


def repeat(b: Builder, i: int, virtual: bool) -> Run:
    """repeat: RUNNING after each success but the ``times``-th; FAILED on failure."""
    return _counted(b, i, virtual, counts=SUCCEEDED)


def retry(b: Builder, i: int, virtual: bool) -> Run:
    """retry: RUNNING after each failure but the ``times``-th; SUCCEEDED on success."""
    return _counted(b, i, virtual, counts=FAILED)


def _counted(b: Builder, i: int, virtual: bool, counts: Status) -> Run:
    """Repeat (count successes) or retry (count failures) up to ``times``."""
    node = b.tree.nodes[i]
    assert isinstance(node, Repeat | Retry)
    child, times = only_child(b, i, virtual), node.times

    def counted(state: Any, m: AgentMemory) -> tuple[Status, float]:
        slots = m.slots
        status, reward = child(state, m)
        if status is RUNNING:
            return RUNNING, reward
        if status is counts:
            done = slots[i] + 1
            if done < times:
                slots[i] = done
                return RUNNING, reward
        slots[i] = 0
        return status, reward

    return counted


def timeout(b: Builder, i: int, virtual: bool) -> Run:
    """timeout: FAILED and the child halted when still RUNNING after ``ticks`` ticks of a run."""
    node = b.tree.nodes[i]
    assert isinstance(node, Timeout)
    child, limit = only_child(b, i, virtual), node.ticks
    halt = b.halter(b.tree.children[i][0])

    def timeout(state: Any, m: AgentMemory) -> tuple[Status, float]:
        slots = m.slots
        ticks = slots[i] + 1
        status, reward = child(state, m)
        if status is RUNNING:
            if ticks >= limit:
                halt(m)
                slots[i] = 0
                return FAILED, reward
            slots[i] = ticks
            return RUNNING, reward
        slots[i] = 0
        return status, reward

    return timeout
