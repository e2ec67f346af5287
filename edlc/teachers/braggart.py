"""A teacher that promises more than it delivers: the trust test of the HADES demo.

It teaches good routes from a fixed map (by default the true world at the start, like the oracle;
it never learns) but advertises ``promise`` times the reward its plan can deliver, at
``1 / promise`` of the damage: its plans are fine, its promises are not. Students who compare
what they got with what was promised soon trust it less than an honest teacher and stop taking
its plans.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from edlc.sim.graph import NavGraph
from edlc.teachers.base import TeacherError, scalar
from edlc.teachers.oracle import OracleTeacher
from edlc.teachers.plan import Plan

__all__ = ["BraggartTeacher"]


class BraggartTeacher(OracleTeacher):
    """An over-promising static teacher.

    Args:
        model: The map it teaches from.
        promise: Factor by which it inflates the expected reward and deflates the expected damage.
        **kwargs: As for :class:`~edlc.teachers.oracle.OracleTeacher` (``name`` defaults to
            ``"braggart"``).
    """

    def __init__(self, model: NavGraph, *, promise: float = 3.0, **kwargs: Any) -> None:
        self.promise = float(promise)
        kwargs.setdefault("name", "braggart")
        super().__init__(model, **kwargs)

    def _make_plan(self, episode: int) -> Plan:
        honest = super()._make_plan(episode)
        self._honest_plan = honest
        return honest.replace(
            expected_reward=honest.expected_reward * self.promise,
            expected_damage=honest.expected_damage / self.promise,
        )

    def advert_inputs(self) -> tuple[Plan, float, float]:
        """The honest plan, exploration 0 and the promise factor (reward up, damage down)."""
        return self._honest_plan, 0.0, self.promise

    def state_dict(self) -> dict[str, Any]:
        """Snapshot (the oracle's, marked as a braggart with its promise factor)."""
        state = super().state_dict()
        state["kind"] = "braggart"
        state["promise"] = self.promise
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a snapshot made by :meth:`state_dict` (the oracle's, then the promise)."""
        if scalar(state.get("kind")) != "braggart":
            raise TeacherError(
                f"not a braggart teacher snapshot (kind={scalar(state.get('kind'))!r})"
            )
        super().load_state_dict({**state, "kind": "oracle"})
        self.promise = float(scalar(state.get("promise", self.promise)))
