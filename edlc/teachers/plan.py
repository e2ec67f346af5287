"""Plans: what a teacher hands a student, as arrays.

A :class:`Plan` holds, for each target (home first, then the victim sites), the next hop from every
node (``next_hop[k, u]``, -1 if the teacher knows no path) and the teacher's path cost
(``cost_to_target[k, u]``, ``inf`` if none), plus the teacher's epsilon and its expected reward and
damage per delivery. :func:`compute_plan` builds one from a graph with one reverse Dijkstra per
target (scipy's results; :mod:`edlc.sim.shortest`), which is the teacher's "dynamic programming"
step.

Expected values (per delivery, i.e. per round trip home -> site -> home, from the teacher's model):
``expected_damage`` is the mean over reachable victim sites of the round-trip path cost and
``expected_reward = pickup_reward + dropoff_reward - expected_damage`` (``-inf`` when no site is
reachable). Waiting at a site until a victim is located is not counted.

At a target itself the original Floyd-Warshall tables held the best round trip through a neighbour
(``next[t][t]``): a robot that has not located a victim yet leaves and comes back. We keep that:
``next_hop[k, targets[k]]`` is the neighbour ``w`` minimising ``cost(t, w) + cost_to_target[k, w]``.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from edlc.sim.graph import NavGraph
from edlc.sim.shortest import reverse_dijkstra, round_trip_hops

__all__ = [
    "DEFAULT_MOVE_NODE",
    "Plan",
    "PlanDivergence",
    "compare_plans",
    "compute_plan",
    "shortest_to_targets",
]

DEFAULT_MOVE_NODE = "move"
"""Default XBT node id under which a plan's next-hop table is filed in ``Plan.decisions``."""


def shortest_to_targets(
    graph: NavGraph, targets: Sequence[int] | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Costs and next hops from every node toward each target.

    Runs Dijkstra on the transposed graph from each target
    (:func:`edlc.sim.shortest.reverse_dijkstra`: scipy's results, bit for bit, from a compiled
    kernel on large graphs): the predecessor of ``u`` in the reversed graph is the successor of
    ``u`` on a cheapest ``u -> target`` path.

    Args:
        graph: The graph (costs must be >= 0).
        targets: ``K`` target node ids.

    Returns:
        ``(cost, next_hop)``: float64 ``(K, n)`` path costs (``inf`` unreachable) and int32
        ``(K, n)`` next hops (-1 unreachable; at the target itself the best round-trip neighbour).
    """
    targets = np.asarray(targets, dtype=np.int64).reshape(-1)
    n = graph.n_nodes
    if targets.size == 0:
        return np.zeros((0, n)), np.zeros((0, n), np.int32)
    dist, next_hop = reverse_dijkstra(graph, targets)
    round_trip_hops(graph, targets, dist, next_hop)
    return dist, next_hop


def _readonly(array: np.ndarray, dtype: Any) -> np.ndarray:
    array = np.array(array, dtype=dtype, copy=True)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Plan:
    """A teacher's plan (all arrays read-only, shared by every student who accepts it).

    Attributes:
        teacher: Name of the teacher that made it.
        serial: The teacher's plan counter (0 for its first plan, +1 per recompute).
        targets: int32 ``(K,)`` target nodes; ``targets[0]`` is home, the rest victim sites.
        next_hop: int32 ``(K, n)`` next node from each node toward each target, -1 if unknown.
        cost_to_target: float64 ``(K, n)`` the teacher's path cost, ``inf`` if unknown.
        epsilon: Exploration rate the teacher asks its students to use.
        expected_reward: Expected net reward per delivery (see module docstring).
        expected_damage: Expected movement cost per delivery.
        episode: Episode at whose start the plan was computed (0 = before the run).
        decisions: Per XBT node id, the decision table for that node (by default
            ``{"move": next_hop}``; the same array object, not a copy).
        target_slot: int32 ``(n,)`` row of each node in ``targets`` (-1 if not a target).
    """

    teacher: str
    serial: int
    targets: np.ndarray
    next_hop: np.ndarray
    cost_to_target: np.ndarray
    epsilon: float
    expected_reward: float
    expected_damage: float
    episode: int = 0
    decisions: Mapping[str, np.ndarray] = field(default_factory=dict)
    target_slot: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        targets = _readonly(self.targets, np.int32).reshape(-1)
        next_hop = _readonly(self.next_hop, np.int32)
        cost = _readonly(self.cost_to_target, np.float64)
        if next_hop.ndim != 2 or next_hop.shape[0] != targets.size or cost.shape != next_hop.shape:
            raise ValueError("plan: next_hop and cost_to_target must have shape (K, n)")
        n = next_hop.shape[1]
        slot = np.full(n, -1, dtype=np.int32)
        slot[targets[::-1]] = np.arange(targets.size, dtype=np.int32)[::-1]  # first row wins
        slot.setflags(write=False)
        decisions = dict(self.decisions) or {DEFAULT_MOVE_NODE: next_hop}
        decisions = {
            k: (next_hop if v is self.next_hop else _readonly(v, np.asarray(v).dtype))
            for k, v in decisions.items()
        }
        for name, value in (
            ("targets", targets),
            ("next_hop", next_hop),
            ("cost_to_target", cost),
            ("target_slot", slot),
            ("decisions", decisions),
            ("epsilon", float(self.epsilon)),
            ("expected_reward", float(self.expected_reward)),
            ("expected_damage", float(self.expected_damage)),
            ("serial", int(self.serial)),
            ("episode", int(self.episode)),
        ):
            object.__setattr__(self, name, value)

    @property
    def n_nodes(self) -> int:
        """Number of nodes the tables cover."""
        return int(self.next_hop.shape[1])

    @property
    def home(self) -> int:
        """The home node (first target)."""
        return int(self.targets[0])

    @property
    def sites(self) -> np.ndarray:
        """The victim sites (all targets but the first)."""
        return self.targets[1:]

    def hop(self, target: Any, node: Any) -> Any:
        """Next hop from ``node`` toward ``target`` (vectorized; -1 if unknown or not a target)."""
        slot = self.target_slot[np.asarray(target)]
        out = np.where(slot >= 0, self.next_hop[np.maximum(slot, 0), np.asarray(node)], -1)
        return int(out) if out.ndim == 0 else out

    def cost(self, target: Any, node: Any) -> Any:
        """The teacher's path cost from ``node`` to ``target`` (vectorized; ``inf`` if unknown)."""
        slot = self.target_slot[np.asarray(target)]
        out = np.where(
            slot >= 0, self.cost_to_target[np.maximum(slot, 0), np.asarray(node)], np.inf
        )
        return float(out) if out.ndim == 0 else out

    def replace(self, **changes: Any) -> Plan:
        """A copy with some fields changed (e.g. ``epsilon`` or a mutated ``next_hop``)."""
        if "next_hop" in changes and "decisions" not in changes:
            changes["decisions"] = {
                k: (changes["next_hop"] if v is self.next_hop else v)
                for k, v in self.decisions.items()
            }
        return dataclasses.replace(self, **changes)

    def digest(self) -> str:
        """SHA-256 (hex) of the tables, targets, epsilon and expectations."""
        h = hashlib.sha256(b"edlc.Plan/1")
        h.update(self.teacher.encode())
        h.update(np.array([self.serial, self.episode], "<i8").tobytes())
        h.update(
            np.array([self.epsilon, self.expected_reward, self.expected_damage], "<f8").tobytes()
        )
        for arr, dtype in (
            (self.targets, "<i4"),
            (self.next_hop, "<i4"),
            (self.cost_to_target, "<f8"),
        ):
            h.update(np.array(arr.shape, "<i8").tobytes())
            h.update(np.ascontiguousarray(arr, dtype=dtype).tobytes())
        for key in sorted(self.decisions):
            h.update(key.encode())
            h.update(np.ascontiguousarray(self.decisions[key]).tobytes())
        return h.hexdigest()


def compute_plan(
    graph: NavGraph,
    *,
    teacher: str,
    serial: int = 0,
    epsilon: float = 0.0,
    episode: int = 0,
    pickup_reward: float = 10.0,
    dropoff_reward: float = 10000.0,
    targets: Sequence[int] | np.ndarray | None = None,
    decision_ids: Sequence[str] = (DEFAULT_MOVE_NODE,),
) -> Plan:
    """Compute a plan from a (model) graph.

    Args:
        graph: The teacher's model of the world.
        teacher: Teacher name recorded in the plan.
        serial: Plan counter.
        epsilon: Exploration rate for the students.
        episode: Episode the plan is made for.
        pickup_reward: Reward for picking up a victim.
        dropoff_reward: Reward for dropping one off at home.
        targets: Target nodes; default ``[graph.home, *graph.sites]``.
        decision_ids: XBT node ids under which ``next_hop`` is filed in ``decisions``.

    Returns:
        The plan.
    """
    if targets is None:
        targets = np.concatenate([[graph.home], graph.sites]).astype(np.int32)
    targets = np.asarray(targets, dtype=np.int32)
    dist, next_hop = shortest_to_targets(graph, targets)
    home = int(targets[0])
    round_trips = dist[1:, home] + dist[0, targets[1:]]  # home -> site, then site -> home
    finite = round_trips[np.isfinite(round_trips)]
    damage = float(finite.mean()) if finite.size else float("inf")
    return Plan(
        teacher=teacher,
        serial=serial,
        targets=targets,
        next_hop=next_hop,
        cost_to_target=dist,
        epsilon=epsilon,
        expected_reward=pickup_reward + dropoff_reward - damage,
        expected_damage=damage,
        episode=episode,
        decisions=dict.fromkeys(decision_ids, next_hop),
    )


@dataclass(frozen=True)
class PlanDivergence:
    """How far a plan is from a reference plan (e.g. the oracle's), over all (target, node).

    Attributes:
        cost_difference: Sum of ``|cost - reference cost|`` where both are finite (the
            original's "difference").
        different_choices: Number of entries whose next hop differs (the original's "bad
            choices").
        reachability_mismatch: Entries finite in one plan and infinite in the other.
    """

    cost_difference: float
    different_choices: int
    reachability_mismatch: int


def compare_plans(reference: Plan, plan: Plan) -> PlanDivergence:
    """Compare two plans over the same targets and nodes."""
    if not np.array_equal(reference.targets, plan.targets) or reference.n_nodes != plan.n_nodes:
        raise ValueError("plans cover different targets or nodes")
    a, b = reference.cost_to_target, plan.cost_to_target
    both = np.isfinite(a) & np.isfinite(b)
    return PlanDivergence(
        cost_difference=float(np.abs(a[both] - b[both]).sum()),
        different_choices=int(np.count_nonzero(reference.next_hop != plan.next_hop)),
        reachability_mismatch=int(np.count_nonzero(np.isfinite(a) != np.isfinite(b))),
    )
