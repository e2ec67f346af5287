"""The oracle teacher: the true map, no exploration, no learning (the paper's blue teacher).

It is given the real graph at the start and plans on it with epsilon 0. It never changes its map
from samples, so it goes stale when the world is damaged, unless the run loop tells it the new
world (:meth:`OracleTeacher.tell`). It still measures how well its fixed map predicts what the
students report (:func:`~edlc.teachers.dp.prediction_error`), which shows when it went stale.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from edlc.sim.graph import NavGraph
from edlc.sim.rescue.samples import Samples
from edlc.teachers.advert import Advert, Advertiser
from edlc.teachers.base import QUIET_FOREVER, TeacherError, UpdateStats, scalar
from edlc.teachers.dp import prediction_error
from edlc.teachers.plan import DEFAULT_MOVE_NODE, Plan, compute_plan

__all__ = ["OracleTeacher"]


class OracleTeacher:
    """Plans on the true graph with epsilon 0 and never learns.

    Args:
        world: The real graph at the start of the run.
        name: Teacher name.
        pickup_reward: Reward for a pickup (for the expected reward of plans).
        dropoff_reward: Reward for a drop-off at home.
        targets: Plan targets; default ``[home, *sites]``.
        decision_ids: XBT node ids under which the next-hop table is filed.
    """

    def __init__(
        self,
        world: NavGraph,
        *,
        name: str = "oracle",
        pickup_reward: float = 10.0,
        dropoff_reward: float = 10000.0,
        targets: Sequence[int] | np.ndarray | None = None,
        decision_ids: Sequence[str] = (DEFAULT_MOVE_NODE,),
    ) -> None:
        self._name = name
        self.pickup_reward = float(pickup_reward)
        self.dropoff_reward = float(dropoff_reward)
        self._targets = None if targets is None else np.asarray(targets, dtype=np.int32)
        self.decision_ids = tuple(decision_ids)
        self._model = world
        self._serial = 0
        self._pending: list[Samples] = []
        self._last: UpdateStats | None = None
        self._advertiser = Advertiser()
        self._plan = self._make_plan(episode=0)

    def _make_plan(self, episode: int) -> Plan:
        return compute_plan(
            self._model,
            teacher=self._name,
            serial=self._serial,
            epsilon=0.0,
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
        """Always 0: the oracle never asks for exploration."""
        return 0.0

    @property
    def model_error(self) -> float:
        """Prediction error of the fixed map on the last episode's samples (``nan`` if none)."""
        return float("nan") if self._last is None else self._last.model_error

    @property
    def model(self) -> NavGraph:
        """The map the oracle plans on."""
        return self._model

    @property
    def last_update(self) -> UpdateStats | None:
        """Statistics of the last episode start."""
        return self._last

    def plan(self) -> Plan:
        """The current plan (unchanged unless :meth:`tell` was called)."""
        return self._plan

    def learn(self, samples: Samples) -> None:
        """Keep samples only to measure the map's error; the map is never changed by them."""
        if len(samples):
            self._pending.append(samples)

    def begin_episode(self, episode: int) -> None:
        """Measure the error of the map on the samples received; the plan stays the same."""
        batch = Samples.concat(self._pending)
        self._pending = []
        self._last = UpdateStats(
            episode=int(episode),
            n_samples=len(batch),
            n_moves=len(batch) - batch.n_failed,
            n_failures=batch.n_failed,
            n_new_edges=0,
            n_deleted_edges=0,
            model_error=prediction_error(self._model, batch),
            epsilon=0.0,
        )

    def end_episode(self) -> None:
        """Nothing to do."""

    def begin_tick(self) -> bool:
        """Nothing to do: the plan changes only when :meth:`tell` is called."""
        return False

    def quiet_ticks(self) -> int:
        """How many of the next :meth:`begin_tick` calls surely make no plan: all of them."""
        return QUIET_FOREVER

    def skip_ticks(self, n: int) -> None:
        """Count ``n`` ticks begun (nothing to count: the oracle plans only when told)."""

    @property
    def advertiser(self) -> Advertiser:
        """The teacher's advertising: its students' earnings and its plan's round trips."""
        return self._advertiser

    def advert_inputs(self) -> tuple[Plan, float, float]:
        """What :meth:`advertise` is made of: the plan, exploration 0, the promise (1)."""
        return self._plan, 0.0, 1.0

    def advertise(self) -> Advert:
        """What following the oracle is worth per delivery (:mod:`edlc.teachers.advert`)."""
        return self._advertiser.advert(*self.advert_inputs())

    def observe_delivery(self, damage: float, ticks: float) -> None:
        """A student who followed the oracle delivered (for :meth:`advertise`)."""
        self._advertiser.earnings.observe(damage, ticks)

    def tell(self, world: NavGraph, episode: int | None = None) -> None:
        """Give the oracle the (new) true map and recompute its plan.

        Args:
            world: The real graph now.
            episode: Episode recorded in the new plan (default: that of the current plan).
        """
        if world.n_nodes != self._model.n_nodes:
            raise TeacherError("oracle: the new world has a different number of nodes")
        self._model = world
        self._serial += 1
        self._plan = self._make_plan(self._plan.episode if episode is None else episode)

    def state_dict(self) -> dict[str, Any]:
        """Snapshot (flat dict of arrays and scalars)."""
        state: dict[str, Any] = {
            "kind": "oracle",
            "format": 1,
            "name": self._name,
            "serial": self._serial,
            "plan_episode": self._plan.episode,
            "pickup_reward": self.pickup_reward,
            "dropoff_reward": self.dropoff_reward,
            "decision_ids": np.array(self.decision_ids, dtype=str),
            "targets": np.array(self._plan.targets),
        }
        state.update(self._model.to_arrays("model."))
        state.update(self._advertiser.earnings.to_arrays())
        # Mid-run state (a run's snapshot; absent from a fresh teacher's artifact): the samples
        # not measured yet and the last episode's statistics.
        if self._pending:
            state.update(Samples.concat(self._pending).to_arrays("pending."))
        if self._last is not None:
            state.update({f"last.{k}": v for k, v in self._last.to_dict().items()})
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a snapshot made by :meth:`state_dict`."""
        if scalar(state.get("kind")) != "oracle":
            raise TeacherError(
                f"not an oracle teacher snapshot (kind={scalar(state.get('kind'))!r})"
            )
        try:
            self._name = str(scalar(state["name"]))
            self._serial = int(scalar(state["serial"]))
            self.pickup_reward = float(scalar(state["pickup_reward"]))
            self.dropoff_reward = float(scalar(state["dropoff_reward"]))
            self.decision_ids = tuple(str(x) for x in np.asarray(state["decision_ids"]).tolist())
            self._targets = np.asarray(state["targets"], dtype=np.int32)
            self._model = NavGraph.from_arrays(state, "model.")
            episode = int(scalar(state["plan_episode"]))
        except KeyError as exc:
            raise TeacherError(f"oracle snapshot lacks {exc.args[0]!r}") from None
        self._pending = [Samples.from_arrays(state, "pending.")] if "pending.src" in state else []
        last = {
            f.name: scalar(state[f"last.{f.name}"])
            for f in fields(UpdateStats)
            if f"last.{f.name}" in state
        }
        self._last = UpdateStats(**last) if len(last) == len(fields(UpdateStats)) else None
        self._advertiser = Advertiser()
        self._advertiser.earnings.load_arrays(state)
        self._plan = self._make_plan(episode)
