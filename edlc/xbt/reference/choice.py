"""The reference closures of the external choices: external_choice and q_choice.

Both generate their candidates from the state when ticked while not running and try the template
leaf with each in turn, as a choice. q_choice orders the candidates by Q (ties: generator order),
puts a random one first with probability ``epsilon`` (real ticks only) and, on real ticks, updates
``Q(key, candidate)`` from the reward of each finished candidate's whole run.
"""

from __future__ import annotations

from typing import Any

from edlc.xbt.nodes import QChoice, Status
from edlc.xbt.reference.base import (
    FAILED,
    RUNNING,
    SUCCEEDED,
    AgentMemory,
    Builder,
    Run,
    only_child,
)

__all__ = ["external_choice", "q_choice"]


def external_choice(b: Builder, i: int, virtual: bool) -> Run:
    """external_choice: generate candidates when not running, try them in order."""
    gen = b.leaves[i]["generate"].fn
    assert gen is not None  # resolve_leaves(need_reference=True)
    child = only_child(b, i, virtual)

    def external_choice(state: Any, m: AgentMemory) -> tuple[Status, float]:
        slots = m.slots
        if slots[i] is None:
            cands, p = list(gen(state)), 0
        else:
            cands, p = slots[i]
        total = 0.0
        while p < len(cands):
            status, reward = child(state, m, cands[p])
            total += reward
            if status is RUNNING:
                slots[i] = (cands, p)
                return RUNNING, total
            if status is SUCCEEDED:
                slots[i] = None
                return SUCCEEDED, total
            p += 1
        slots[i] = None
        return FAILED, total

    return external_choice


def q_choice(b: Builder, i: int, virtual: bool) -> Run:
    """q_choice: as external_choice with candidates ordered by Q, exploration and Q updates."""
    node = b.tree.nodes[i]
    assert isinstance(node, QChoice)
    gen, keyfn = b.leaves[i]["generate"].fn, b.leaves[i]["key"].fn
    assert gen is not None and keyfn is not None  # resolve_leaves(need_reference=True)
    child = only_child(b, i, virtual)
    eps, alpha, initial = node.epsilon, node.alpha, node.initial
    slot = b.tree.explore_slot.get(i) if not virtual else None
    uniforms = b.uniforms

    def activate(state: Any, m: AgentMemory) -> list[Any]:
        cands, key = list(gen(state)), keyfn(state)
        table = m.q[i]
        values = [table.get((key, c), initial) for c in cands]
        order = sorted(range(len(cands)), key=lambda j: -values[j])
        if slot is not None:  # exploring, real tick: two draws per activation
            u0, u1 = uniforms(slot)
            if cands and u0 < eps:
                j = min(int(u1 * len(cands)), len(cands) - 1)
                order.remove(j)
                order.insert(0, j)
        return [[cands[j] for j in order], 0, key, 0.0]

    def q_choice(state: Any, m: AgentMemory) -> tuple[Status, float]:
        slots = m.slots
        mem = slots[i] if slots[i] is not None else activate(state, m)
        cands, p, key, run_reward = mem
        total = 0.0
        while p < len(cands):
            status, reward = child(state, m, cands[p])
            total += reward
            run_reward += reward
            if status is RUNNING:
                mem[1], mem[3] = p, run_reward
                slots[i] = mem
                return RUNNING, total
            if not virtual:  # learn from the finished candidate's whole run
                table = m.q[i]
                old = table.get((key, cands[p]), initial)
                table[(key, cands[p])] = old + alpha * (run_reward - old)
            run_reward = 0.0
            if status is SUCCEEDED:
                slots[i] = None
                return SUCCEEDED, total
            p += 1
        slots[i] = None
        return FAILED, total

    return q_choice
