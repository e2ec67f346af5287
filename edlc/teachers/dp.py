"""The DP teacher: learns its map from the students' samples and plans on it.

Re-implements the learning teacher of the original experiment (``hoelzl/Xbt.lua``:
``src/xbt/graph.lua`` ``update_edge_reward(s)`` and ``src/example/teacher_student.lua``
``start_episode``; see ``docs/original-experiment.md``). At each episode start it folds the
samples it received, in order, into its model:

* a move on an edge the model knows updates the edge's running mean cost
  (``mean += (sample - mean) / (occurrences + 1)``; the map's own cost counts as
  ``initial_occurrences`` samples);
* a move on an edge the model lacks adds the edge with the sample's cost;
* a failure (the planned hop does not exist) deletes the edge.

It then recomputes its plan (reverse Dijkstra per target, :func:`~edlc.teachers.plan.compute_plan`)
and its epsilon from the update ratio (:class:`EpsilonSchedule`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from edlc import portable_math
from edlc.sim.graph import NavGraph
from edlc.sim.rescue.samples import Samples, SamplesError
from edlc.teachers.base import TeacherError, UpdateStats, scalar
from edlc.teachers.plan import DEFAULT_MOVE_NODE, Plan, compute_plan

__all__ = ["DPTeacher", "EpsilonSchedule", "FoldStats", "fold_samples", "prediction_error"]


@dataclass(frozen=True)
class EpsilonSchedule:
    """The original epsilon rule: ``eps <- min(cap, k * eps * ratio ** a)`` at each episode start.

    With ``pin_at_floor`` (the original): once ``eps <= floor`` at an episode start, epsilon is
    set to ``floor`` and stays there forever, whatever the error; a step may first undershoot the
    floor for one episode. Without it, every step is clamped to ``[floor, cap]`` and epsilon rises
    again when the error does. An episode without samples squares epsilon instead.

    Attributes:
        k: Gain (original 25).
        a: Exponent on the update ratio (original 0.6).
        cap: Largest epsilon (original 0.8).
        floor: Smallest epsilon (original 0.01).
        initial: Epsilon before the first episode (original 0.999999999).
        pin_at_floor: Reproduce the original's pinning quirk.
        max_rise: Eagerness to explore again (only without pinning): a rising step multiplies
            epsilon by at most this factor per episode (``inf``: jump at once, up to ``cap``).
    """

    k: float = 25.0
    a: float = 0.6
    cap: float = 0.8
    floor: float = 0.01
    initial: float = 0.999999999
    pin_at_floor: bool = True
    max_rise: float = float("inf")

    def step(self, eps: float, ratio: float | None) -> float:
        """Epsilon for the next episode given this update's ratio (``None``: no samples)."""
        if self.pin_at_floor and not eps > self.floor:
            return self.floor
        if ratio is None or np.isnan(ratio):
            new = eps * eps
        elif np.isinf(ratio):
            new = self.cap
        else:
            new = min(self.cap, self.k * eps * portable_math.power(ratio, self.a))
        if self.pin_at_floor:
            return new
        if new > eps:
            new = min(new, eps * self.max_rise)
        return min(self.cap, max(self.floor, new))


@dataclass(frozen=True)
class FoldStats:
    """Counts and the update ratio of one :func:`fold_samples` call."""

    n_samples: int
    n_moves: int
    n_failures: int
    n_new_edges: int
    n_deleted_edges: int
    ratio: float


def _check(graph: NavGraph, samples: Samples) -> None:
    n = graph.n_nodes
    for name in ("src", "dst"):
        arr = getattr(samples, name)
        if arr.size and (arr.min() < 0 or arr.max() >= n):
            raise SamplesError(f"samples: {name} out of range 0..{n - 1}")
    if np.any(samples.src == samples.dst):
        raise SamplesError("samples: a move from a node to itself")
    moves = samples.cost[~samples.failed]
    if moves.size and (not np.all(np.isfinite(moves)) or moves.min() < 0):
        raise SamplesError("samples: move costs must be finite and >= 0")


def prediction_error(graph: NavGraph, samples: Samples) -> float:
    """Error of a fixed model: ``sum |observed - cost| / sum cost`` over the moves.

    ``inf`` if a failure or a move on an edge the model lacks is among the samples, ``nan``
    without samples.
    """
    if not len(samples):
        return float("nan")
    _check(graph, samples)
    if samples.n_failed:
        return float("inf")
    idx = np.asarray(graph.edge_index(samples.src, samples.dst))
    if np.any(idx < 0):
        return float("inf")
    predicted = graph.cost[idx]
    return _ratio(np.abs(samples.cost - predicted).sum(), predicted.sum())


def _ratio(diff: float, total: float) -> float:
    if total > 0:
        return float(diff / total)
    return 0.0 if diff == 0 else float("inf")


def fold_samples(
    graph: NavGraph,
    occurrences: np.ndarray,
    samples: Samples,
    *,
    initial_occurrences: float = 1.0,
) -> tuple[NavGraph, np.ndarray, FoldStats]:
    """Fold samples, in order, into a model (vectorized; same result as one-by-one).

    Args:
        graph: The model.
        occurrences: Samples counted so far per model edge (aligned with the edge arrays).
        samples: The samples, in the order they happened.
        initial_occurrences: Weight of the first sample of a newly discovered edge.

    Returns:
        ``(new_model, new_occurrences, stats)``. ``stats.ratio`` is the original update ratio:
        ``sum |sample - running mean before it| / sum |running mean before it|`` over moves on
        known edges, where every failure and every move on an unknown edge adds ``(1, inf)``.
    """
    n, m = graph.n_nodes, graph.n_edges
    if not initial_occurrences > 0:
        raise ValueError("initial_occurrences must be > 0")
    occurrences = np.asarray(occurrences, dtype=np.float64)
    if occurrences.shape != (m,):
        raise ValueError(f"occurrences must have {m} entries")
    total = len(samples)
    if total == 0:
        return graph, occurrences, FoldStats(0, 0, 0, 0, 0, float("nan"))
    _check(graph, samples)
    keys = samples.src.astype(np.int64) * n + samples.dst
    order = np.argsort(keys, kind="stable")
    k, s, f = keys[order], samples.cost[order], samples.failed[order]
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    n_groups = starts.size
    gid = np.repeat(np.arange(n_groups), np.diff(np.r_[starts, total]))
    pos = np.arange(total) - starts[gid]
    gkey = k[starts]
    e0 = np.asarray(graph.edge_index(gkey // n, gkey % n))
    known = e0 >= 0

    last_fail = np.full(n_groups, -1, dtype=np.int64)
    np.maximum.at(last_fail, gid, np.where(f, pos, -1))
    tail = ~f & (pos > last_fail[gid])
    tail_cnt = np.bincount(gid[tail], minlength=n_groups).astype(np.float64)
    tail_sum = np.bincount(gid[tail], weights=s[tail], minlength=n_groups)
    first = np.zeros(n_groups)
    tail_idx = np.flatnonzero(tail)
    groups_with_tail, first_at = np.unique(gid[tail_idx], return_index=True)
    first[groups_with_tail] = s[tail_idx[first_at]]

    base = known & (last_fail < 0)  # edge in the model when the tail starts
    created = ~base & (tail_cnt > 0)
    final = base | created
    w0 = np.where(base, occurrences[np.maximum(e0, 0)] if m else 0.0, 0.0)
    m0 = np.where(base, graph.cost[np.maximum(e0, 0)] if m else 0.0, 0.0)
    w_new = np.where(base, w0 + tail_cnt, initial_occurrences + tail_cnt - 1)
    sum_new = np.where(base, w0 * m0 + tail_sum, initial_occurrences * first + tail_sum - first)
    mean_new = np.divide(sum_new, w_new, out=np.zeros(n_groups), where=w_new > 0)

    n_fail = int(np.count_nonzero(f))
    if n_fail or not np.all(known):
        ratio = float("inf")
    else:  # all moves on known edges: running mean before each sample
        prior_w, prior_m = occurrences[e0][gid], graph.cost[e0][gid]
        dev = s - prior_m  # cumulate deviations: exact samples give exactly 0
        cs = np.cumsum(dev)
        excl = cs - dev - (cs[starts] - dev[starts])[gid]
        before = prior_m + excl / (prior_w + pos)
        ratio = _ratio(np.abs(s - before).sum(), np.abs(before).sum())

    keep = np.ones(m, dtype=bool)
    keep[e0[known & ~final]] = False
    cost = graph.cost.copy()
    occ = occurrences.copy()
    upd = known & final
    cost[e0[upd]] = mean_new[upd]
    occ[e0[upd]] = w_new[upd]
    add = ~known & final
    new_keys = np.concatenate([graph.keys[keep], gkey[add]])
    new_cost = np.concatenate([cost[keep], mean_new[add]])
    new_occ = np.concatenate([occ[keep], w_new[add]])
    srt = np.argsort(new_keys, kind="stable")
    new_keys, new_cost, new_occ = new_keys[srt], new_cost[srt], new_occ[srt]
    model = graph.with_edges(new_keys // n, new_keys % n, np.maximum(new_cost, 0.0))
    stats = FoldStats(
        n_samples=total,
        n_moves=total - n_fail,
        n_failures=n_fail,
        n_new_edges=int(np.count_nonzero(add)),
        n_deleted_edges=int(np.count_nonzero(known & ~final)),
        ratio=ratio,
    )
    return model, new_occ, stats


class DPTeacher:
    """A learning teacher with an imperfect map (the paper's red and black teachers).

    Args:
        model: The initial map (e.g. :func:`edlc.sim.generate.teacher_map` of the real graph).
        name: Teacher name.
        schedule: Epsilon rule; its parameters are the teacher's eagerness to exploit.
        pickup_reward: Reward for a pickup (for the expected reward of plans).
        dropoff_reward: Reward for a drop-off at home.
        initial_occurrences: How many samples the map's own cost of an edge is worth (also the
            weight of the first sample of a discovered edge; the original's 1).
        targets: Plan targets; default ``[home, *sites]`` of the model.
        decision_ids: XBT node ids under which the next-hop table is filed.
    """

    def __init__(
        self,
        model: NavGraph,
        *,
        name: str = "dp",
        schedule: EpsilonSchedule | None = None,
        pickup_reward: float = 10.0,
        dropoff_reward: float = 10000.0,
        initial_occurrences: float = 1.0,
        targets: Sequence[int] | np.ndarray | None = None,
        decision_ids: Sequence[str] = (DEFAULT_MOVE_NODE,),
    ) -> None:
        self._name = name
        self.schedule = schedule or EpsilonSchedule()
        self.pickup_reward = float(pickup_reward)
        self.dropoff_reward = float(dropoff_reward)
        self.initial_occurrences = float(initial_occurrences)
        self._targets = None if targets is None else np.asarray(targets, dtype=np.int32)
        self.decision_ids = tuple(decision_ids)
        self._model = model
        self._occ = np.full(model.n_edges, self.initial_occurrences)
        self._epsilon = float(self.schedule.initial)
        self._serial = 0
        self._pending: list[Samples] = []
        self._last: UpdateStats | None = None
        self._plan = self._make_plan(episode=0)

    def _make_plan(self, episode: int) -> Plan:
        return compute_plan(
            self._model,
            teacher=self._name,
            serial=self._serial,
            epsilon=self._epsilon,
            episode=episode,
            pickup_reward=self.pickup_reward,
            dropoff_reward=self.dropoff_reward,
            targets=self._targets,
            decision_ids=self.decision_ids,
        )

    @property
    def name(self) -> str:
        """Teacher name."""
        return self._name

    @property
    def epsilon(self) -> float:
        """Current epsilon."""
        return self._epsilon

    @property
    def model_error(self) -> float:
        """Update ratio of the last fold (``nan`` before any samples)."""
        return float("nan") if self._last is None else self._last.model_error

    @property
    def model(self) -> NavGraph:
        """The current model."""
        return self._model

    @property
    def occurrences(self) -> np.ndarray:
        """Samples counted per model edge (a copy)."""
        return self._occ.copy()

    @property
    def last_update(self) -> UpdateStats | None:
        """Statistics of the last update."""
        return self._last

    @property
    def n_pending(self) -> int:
        """Samples received since the last update."""
        return sum(len(b) for b in self._pending)

    def plan(self) -> Plan:
        """The current plan."""
        return self._plan

    def learn(self, samples: Samples) -> None:
        """Keep a student's samples for the next update."""
        if len(samples):
            self._pending.append(samples)

    def begin_episode(self, episode: int) -> None:
        """Fold pending samples, update epsilon, recompute the plan."""
        batch = Samples.concat(self._pending)
        self._pending = []
        self._model, self._occ, stats = fold_samples(
            self._model, self._occ, batch, initial_occurrences=self.initial_occurrences
        )
        self._epsilon = self.schedule.step(self._epsilon, stats.ratio if len(batch) else None)
        self._serial += 1
        self._plan = self._make_plan(episode)
        self._last = UpdateStats(
            episode=int(episode),
            n_samples=stats.n_samples,
            n_moves=stats.n_moves,
            n_failures=stats.n_failures,
            n_new_edges=stats.n_new_edges,
            n_deleted_edges=stats.n_deleted_edges,
            model_error=stats.ratio,
            epsilon=self._epsilon,
        )

    def end_episode(self) -> None:
        """Nothing to do: the DP teacher updates at episode starts, as the original did."""

    def state_dict(self) -> dict[str, Any]:
        """Snapshot (flat dict of arrays and scalars)."""
        state: dict[str, Any] = {
            "kind": "dp",
            "format": 1,
            "name": self._name,
            "epsilon": self._epsilon,
            "serial": self._serial,
            "plan_episode": self._plan.episode,
            "pickup_reward": self.pickup_reward,
            "dropoff_reward": self.dropoff_reward,
            "initial_occurrences": self.initial_occurrences,
            "decision_ids": np.array(self.decision_ids, dtype=str),
            "targets": np.array(self._plan.targets),
            "occurrences": self._occ.copy(),
        }
        for f in fields(EpsilonSchedule):
            state[f"schedule.{f.name}"] = getattr(self.schedule, f.name)
        if self._last is not None:
            state.update({f"last.{k}": v for k, v in self._last.to_dict().items()})
        state.update(self._model.to_arrays("model."))
        state.update(Samples.concat(self._pending).to_arrays("pending."))
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a snapshot made by :meth:`state_dict` (plan recomputed, bit-identical)."""
        if scalar(state.get("kind")) != "dp":
            raise TeacherError(f"not a DP teacher snapshot (kind={scalar(state.get('kind'))!r})")
        try:
            self._name = str(scalar(state["name"]))
            self.schedule = EpsilonSchedule(
                **{f.name: scalar(state[f"schedule.{f.name}"]) for f in fields(EpsilonSchedule)}
            )
            self.pickup_reward = float(scalar(state["pickup_reward"]))
            self.dropoff_reward = float(scalar(state["dropoff_reward"]))
            self.initial_occurrences = float(scalar(state["initial_occurrences"]))
            self.decision_ids = tuple(str(x) for x in np.asarray(state["decision_ids"]).tolist())
            self._targets = np.asarray(state["targets"], dtype=np.int32)
            self._model = NavGraph.from_arrays(state, "model.")
            self._occ = np.asarray(state["occurrences"], dtype=np.float64).copy()
            self._epsilon = float(scalar(state["epsilon"]))
            self._serial = int(scalar(state["serial"]))
            pending = Samples.from_arrays(state, "pending.")
            last = {
                f.name: scalar(state[f"last.{f.name}"])
                for f in fields(UpdateStats)
                if f"last.{f.name}" in state
            }
            plan_episode = int(scalar(state["plan_episode"]))
        except KeyError as exc:
            raise TeacherError(f"DP teacher snapshot lacks {exc.args[0]!r}") from None
        if self._occ.shape != (self._model.n_edges,):
            raise TeacherError("DP teacher snapshot: occurrences do not match the model edges")
        self._pending = [pending] if len(pending) else []
        self._last = UpdateStats(**last) if len(last) == len(fields(UpdateStats)) else None
        self._plan = self._make_plan(plan_episode)
