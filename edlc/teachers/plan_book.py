"""The plan book: a school's distinct plans in numbered slots, their tables stacked.

Students hold slot numbers (``arrays.plan``), so a table is shared by every student that took it
unchanged; a plan the channel changed gets a slot of its own. What a slot says (next hop, cost to a
target) is looked up here for the rescue leaves. See ``docs/teachers.md`` (the school).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from edlc.teachers.plan import Plan

__all__ = ["PlanBook", "group_rows"]


def group_rows(group: int, n_targets: int) -> np.ndarray:
    """Rows of the next-hop table (targets) a decision group uses: home (0), or the sites."""
    return np.arange(1) if group == 0 else np.arange(1, n_targets)


class PlanBook:
    """Distinct plans in slots, with their next-hop tables stacked for vectorized lookups."""

    def __init__(self) -> None:
        self.plans: list[Plan] = []
        self._stack: np.ndarray | None = None
        self._costs: np.ndarray | None = None
        self._promises: np.ndarray | None = None

    def add(self, plan: Plan) -> int:
        """Store a plan; return its slot."""
        self.plans.append(plan)
        self._stack = self._costs = self._promises = None
        return len(self.plans) - 1

    @property
    def promises(self) -> np.ndarray:
        """``(P, 2)`` each slot's expected (reward, damage) per delivery."""
        if self._promises is None:
            self._promises = np.array(
                [(p.expected_reward, p.expected_damage) for p in self.plans], np.float64
            ).reshape(-1, 2)
        return self._promises

    @property
    def tables(self) -> np.ndarray:
        """``(P, K, n)`` next-hop tables of all slots."""
        if self._stack is None:
            self._stack = np.stack([p.next_hop for p in self.plans])
        return self._stack

    @property
    def costs(self) -> np.ndarray:
        """``(P, K, n)`` the plans' costs to each target (``inf`` where unknown)."""
        if self._costs is None:
            self._costs = np.stack([p.cost_to_target for p in self.plans])
        return self._costs

    def compact(self, in_use: np.ndarray, keep: Sequence[int]) -> np.ndarray:
        """Drop slots nobody holds (except ``keep``); return the old -> new slot map."""
        used = np.zeros(len(self.plans), bool)
        held = in_use[in_use >= 0]
        used[held] = True
        used[list(keep)] = True
        remap = np.full(len(self.plans) + 1, -1, np.int32)
        remap[:-1][used] = np.arange(int(used.sum()), dtype=np.int32)
        self.plans = [p for p, u in zip(self.plans, used, strict=True) if u]
        self._stack = self._costs = self._promises = None
        return remap

    # -- what a slot says (the rescue leaves' lookups) -------------------------------------------
    def next_hop(self, plan: np.ndarray, target: np.ndarray, node: np.ndarray) -> np.ndarray:
        """Next hop of each robot's plan toward its target (-1 without plan or target)."""
        valid = (plan >= 0) & (target >= 0)
        if valid.all():
            return self.tables[plan, target, node].astype(np.int64)
        out = np.full(plan.shape, -1, np.int64)
        out[valid] = self.tables[plan[valid], target[valid], node[valid]]
        return out

    def next_hop_one(self, plan: int, target: int, node: int) -> int:
        """Next hop of one plan slot toward a target (-1 without plan or target)."""
        if plan < 0 or target < 0:
            return -1
        return int(self.tables[plan, target, node])

    def cost_to_target(self, plan: np.ndarray, target: np.ndarray, node: np.ndarray) -> np.ndarray:
        """The plans' cost from ``node`` to the target (``inf`` without plan, target or path)."""
        valid = (plan >= 0) & (target >= 0)
        out = np.full(plan.shape, np.inf)
        out[valid] = self.costs[plan[valid], target[valid], node[valid]]
        return out

    def cost_to_target_one(self, plan: int, target: int, node: int) -> float:
        """The plan's cost from ``node`` to a target (``inf`` without plan, target or path)."""
        if plan < 0 or target < 0:
            return float("inf")
        return float(self.costs[plan, target, node])

    def held_rows(self, held: list[int], groups: list[int], shape: tuple[int, int]) -> np.ndarray:
        """The rows a student holds now for these groups (slots ``held``; -1 where none)."""
        parts = []
        for slot, g in zip(held, groups, strict=True):
            rows = group_rows(g, shape[0])
            if slot >= 0:
                parts.append(self.plans[slot].next_hop[rows])
            else:
                parts.append(np.full((rows.size, shape[1]), -1, np.int32))
        return np.concatenate(parts)
