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
from edlc._jit import announce_compile
from edlc.sim.graph import NavGraph
from edlc.sim.rescue.samples import Samples, SamplesError
from edlc.teachers.advert import Advert, Advertiser
from edlc.teachers.base import QUIET_FOREVER, TeacherError, UpdateStats, scalar
from edlc.teachers.fold_kernel import fold_groups
from edlc.teachers.plan import DEFAULT_MOVE_NODE, Plan, compute_plan

__all__ = [
    "ERRORS",
    "DPTeacher",
    "EpsilonSchedule",
    "FoldStats",
    "fold_samples",
    "prediction_error",
]


ERRORS = ("ratio", "plan")
"""The model errors an :class:`EpsilonSchedule` can be driven by."""


@dataclass(frozen=True)
class EpsilonSchedule:
    """The epsilon rule: ``eps <- min(cap, k * eps * error ** a)`` at each episode start.

    ``error`` names the model error that drives it (see :class:`FoldStats`):

    * ``"ratio"`` (the original): the update ratio, infinite on any failure or discovered edge,
      so that any such report sends epsilon to ``cap``.
    * ``"plan"``: the bounded plan error (relative cost deviations, plus one mean edge cost per
      model edge reported missing, discovered edges not counted). ``k`` is then the teacher's
      eagerness: epsilon falls when ``error < k ** (-1 / a)`` and rises otherwise, so a small
      ``k`` exploits a freshly repaired model and a large ``k`` answers model errors with
      exploration.

    With ``pin_at_floor`` (the original): once ``eps <= floor`` at an episode start, epsilon is
    set to ``floor`` and stays there forever, whatever the error; a step may first undershoot the
    floor for one episode. Without it, every step is clamped to ``[floor, cap]`` and epsilon rises
    again when the error does. An episode without samples squares epsilon instead.

    Attributes:
        k: Gain (original 25).
        a: Exponent on the error (original 0.6).
        cap: Largest epsilon (original 0.8).
        floor: Smallest epsilon (original 0.01).
        initial: Epsilon before the first episode (original 0.999999999).
        pin_at_floor: Reproduce the original's pinning quirk.
        max_rise: Only without pinning: a rising step multiplies epsilon by at most this factor
            per episode (``inf``: no limit).
        error: ``"ratio"`` or ``"plan"`` (above).
    """

    k: float = 25.0
    a: float = 0.6
    cap: float = 0.8
    floor: float = 0.01
    initial: float = 0.999999999
    pin_at_floor: bool = True
    max_rise: float = float("inf")
    error: str = "ratio"

    def __post_init__(self) -> None:
        if self.error not in ERRORS:
            raise ValueError(f"error must be one of {', '.join(ERRORS)}, not {self.error!r}")

    def step(self, eps: float, error: float | None) -> float:
        """Epsilon for the next episode given this update's error (``None``: no samples)."""
        if self.pin_at_floor and not eps > self.floor:
            return self.floor
        if error is None or np.isnan(error):
            new = eps * eps
        elif np.isinf(error):
            new = self.cap
        else:
            new = min(self.cap, self.k * eps * portable_math.power(error, self.a))
        if self.pin_at_floor:
            return new
        if new > eps:
            new = min(new, eps * self.max_rise)
        return min(self.cap, max(self.floor, new))


@dataclass(frozen=True)
class FoldStats:
    """Counts and the model errors of one :func:`fold_samples` call.

    Attributes:
        n_samples: Samples folded.
        n_moves: Successful moves among them.
        n_failures: Failures among them.
        n_new_edges: Edges added to the model.
        n_deleted_edges: Edges removed from the model.
        ratio: The original update ratio ``moves_diff / moves_total``, ``inf`` if any failure or
            move on an edge the model lacked is among the samples.
        moves_diff: ``sum |sample - running mean before it|`` over the moves on edges the model
            knew and kept (no failure of that edge among the samples).
        moves_total: ``sum |running mean before it|`` over the same moves.
        failure_cost: One mean model edge cost per model edge reported missing (failures on
            edges the model had already dropped, e.g. from a student's older plan, are no error
            of the model).
    """

    n_samples: int
    n_moves: int
    n_failures: int
    n_new_edges: int
    n_deleted_edges: int
    ratio: float
    moves_diff: float = 0.0
    moves_total: float = 0.0
    failure_cost: float = 0.0

    @classmethod
    def merge(cls, folds: Sequence[FoldStats]) -> FoldStats:
        """The stats of several folds in a row, as one (counts and error sums added).

        ``ratio`` is infinite if any fold's was, else ``sum moves_diff / sum moves_total``
        (for one fold: that fold's ratio, bit for bit); ``nan`` without folds.
        """
        if not folds:
            return cls(0, 0, 0, 0, 0, float("nan"))
        diff = sum(f.moves_diff for f in folds)
        total = sum(f.moves_total for f in folds)
        ratio = float("inf") if any(np.isinf(f.ratio) for f in folds) else _ratio(diff, total)
        return cls(
            n_samples=sum(f.n_samples for f in folds),
            n_moves=sum(f.n_moves for f in folds),
            n_failures=sum(f.n_failures for f in folds),
            n_new_edges=sum(f.n_new_edges for f in folds),
            n_deleted_edges=sum(f.n_deleted_edges for f in folds),
            ratio=ratio,
            moves_diff=diff,
            moves_total=total,
            failure_cost=sum(f.failure_cost for f in folds),
        )

    @property
    def plan_error(self) -> float:
        """The bounded plan error: ``(moves_diff + failure_cost) / (moves_total + failure_cost)``.

        Finite (0 when only discovered edges were reported, ``nan`` without samples).
        """
        if not self.n_samples:
            return float("nan")
        return _ratio(self.moves_diff + self.failure_cost, self.moves_total + self.failure_cost)


_NEWER_SCHEDULE_FIELDS = frozenset({"error"})
"""Schedule fields that older snapshots lack (their defaults are the old behaviour)."""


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
    """Fold samples, in order, into a model (compiled; same result as one-by-one).

    The samples of one edge fold into its running mean in the order they happened; a failure
    deletes the edge (the moves after it make it again). The passes are
    :func:`~edlc.teachers.fold_kernel.fold_groups`.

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
    room = m + total
    new_keys, new_cost, new_occ = np.empty(room, np.int64), np.empty(room), np.empty(room)
    deviation, prior = np.empty(total), np.empty(total)
    announce_compile(fold_groups, "the DP teacher's fold")
    edges, added, deleted, known_failed, all_known = fold_groups(
        (n, graph.indptr, graph.indices, graph.cost, graph.keys, occurrences),
        (samples.src, samples.dst, samples.cost, samples.failed),
        float(initial_occurrences),
        (new_keys, new_cost, new_occ, deviation, prior),
    )
    n_fail = samples.n_failed
    moves_diff = float(deviation.sum())  # (numpy's pairwise sums, as the array form's)
    moves_total = float(prior.sum())
    ratio = float("inf") if n_fail or not all_known else _ratio(moves_diff, moves_total)
    mean_cost = float(graph.cost.mean()) if m else 0.0
    new_keys = new_keys[:edges]
    model = graph.with_edges(new_keys // n, new_keys % n, np.maximum(new_cost[:edges], 0.0))
    stats = FoldStats(
        n_samples=total,
        n_moves=total - n_fail,
        n_failures=n_fail,
        n_new_edges=int(added),
        n_deleted_edges=int(deleted),
        ratio=ratio,
        moves_diff=moves_diff,
        moves_total=moves_total,
        failure_cost=int(known_failed) * mean_cost,
    )
    return model, new_occ[:edges].copy(), stats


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
        replan_every: Also fold the samples received so far and replan every this many ticks
            within an episode (``None``: only at episode starts, as the original). Epsilon still
            changes only at episode starts, from the error of all the episode's folds.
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
        replan_every: int | None = None,
    ) -> None:
        if replan_every is not None and replan_every < 1:
            raise ValueError("replan_every must be >= 1 (or None)")
        self._name = name
        self.schedule = schedule or EpsilonSchedule()
        self.replan_every = replan_every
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
        self._folds: list[FoldStats] = []  # folds since the last epsilon step
        self._episode_tick = 0
        self._advertiser = Advertiser()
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
        """The error that drove the last epsilon step (``nan`` before any samples)."""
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

    def _fold_pending(self) -> None:
        """Fold the pending samples into the model (kept for the episode's error)."""
        batch = Samples.concat(self._pending)
        self._pending = []
        self._model, self._occ, stats = fold_samples(
            self._model, self._occ, batch, initial_occurrences=self.initial_occurrences
        )
        if len(batch):
            self._folds.append(stats)

    def begin_episode(self, episode: int) -> None:
        """Fold pending samples, update epsilon from the episode's folds, recompute the plan."""
        self._fold_pending()
        folds = FoldStats.merge(self._folds)
        self._folds = []
        error = None
        if folds.n_samples:
            error = folds.plan_error if self.schedule.error == "plan" else folds.ratio
        self._epsilon = self.schedule.step(self._epsilon, error)
        self._serial += 1
        self._episode_tick = 0
        self._plan = self._make_plan(episode)
        self._last = UpdateStats(
            episode=int(episode),
            n_samples=folds.n_samples,
            n_moves=folds.n_moves,
            n_failures=folds.n_failures,
            n_new_edges=folds.n_new_edges,
            n_deleted_edges=folds.n_deleted_edges,
            model_error=float("nan") if error is None else error,
            epsilon=self._epsilon,
        )

    def end_episode(self) -> None:
        """Nothing to do: the DP teacher updates at episode starts, as the original did."""

    def begin_tick(self) -> bool:
        """Replan within the episode every ``replan_every`` ticks (if samples came in)."""
        tick = self._episode_tick
        self._episode_tick += 1
        every = self.replan_every
        if every is None or tick == 0 or tick % every or not self._pending:
            return False
        self._fold_pending()
        self._serial += 1
        self._plan = self._make_plan(self._plan.episode)
        return True

    def quiet_ticks(self) -> int:
        """How many of the next :meth:`begin_tick` calls surely make no plan (the compiled school).

        A plan is due at the episode's ticks that are multiples of ``replan_every``.
        """
        every, tick = self.replan_every, self._episode_tick
        if every is None:
            return QUIET_FOREVER
        return every if tick == 0 else -tick % every

    def skip_ticks(self, n: int) -> None:
        """Count ``n`` ticks begun that made no plan (instead of ``n`` :meth:`begin_tick` calls)."""
        self._episode_tick += n

    @property
    def advertiser(self) -> Advertiser:
        """The teacher's advertising: its students' earnings and its plan's round trips."""
        return self._advertiser

    def advert_inputs(self) -> tuple[Plan, float, float]:
        """What :meth:`advertise` is made of: the plan, the exploration rate, the promise (1)."""
        return self._plan, self._epsilon, 1.0

    def advertise(self) -> Advert:
        """What following this teacher is worth per delivery now (:mod:`edlc.teachers.advert`)."""
        return self._advertiser.advert(*self.advert_inputs())

    def observe_delivery(self, damage: float, ticks: float) -> None:
        """A student who followed this teacher delivered (for :meth:`advertise`)."""
        self._advertiser.earnings.observe(damage, ticks)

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
            "replan_every": 0 if self.replan_every is None else self.replan_every,
            "episode_tick": self._episode_tick,
            "folds": np.array(
                [
                    [f.n_samples, f.n_moves, f.n_failures, f.n_new_edges, f.n_deleted_edges]
                    for f in self._folds
                ],
                dtype=np.int64,
            ).reshape(-1, 5),
            "fold_errors": np.array(
                [[f.ratio, f.moves_diff, f.moves_total, f.failure_cost] for f in self._folds],
                dtype=np.float64,
            ).reshape(-1, 4),
        }
        state.update(self._advertiser.earnings.to_arrays())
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
                **{
                    f.name: scalar(state[f"schedule.{f.name}"])
                    for f in fields(EpsilonSchedule)
                    if f"schedule.{f.name}" in state or f.name not in _NEWER_SCHEDULE_FIELDS
                }
            )
            every = int(scalar(state.get("replan_every", 0)))
            self.replan_every = every or None
            self._episode_tick = int(scalar(state.get("episode_tick", 0)))
            counts = np.asarray(state.get("folds", np.zeros((0, 5))), dtype=np.int64)
            errors = np.asarray(state.get("fold_errors", np.zeros((0, 4))), dtype=np.float64)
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
        if counts.shape[0] != errors.shape[0]:
            raise TeacherError("DP teacher snapshot: folds and fold_errors do not match")
        self._folds = [
            FoldStats(*(int(x) for x in c), *(float(x) for x in e))
            for c, e in zip(counts.reshape(-1, 5), errors.reshape(-1, 4), strict=True)
        ]
        self._pending = [pending] if len(pending) else []
        self._last = UpdateStats(**last) if len(last) == len(fields(UpdateStats)) else None
        self._advertiser = Advertiser()
        self._advertiser.earnings.load_arrays(state)
        self._plan = self._make_plan(plan_episode)
