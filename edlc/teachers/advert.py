"""What a teacher advertises: the expected reward of following it, from its plan and its students.

A plan's own expectations (:func:`~edlc.teachers.plan.compute_plan`) are the model's round trip:
they ignore exploration and whatever the model gets wrong, so two teachers with the same model
promise the same even when one of them makes its students wander. The advertisement corrects both:

* **Exploration** (the prior, before any delivery): a student following a teacher with epsilon
  ``e`` takes a random real edge on a fraction ``e`` of its moves. Counting such a move as wasted
  (it costs a typical edge and makes no progress), a round trip of ``H`` hops and damage ``D``
  takes ``H / (1 - e)`` moves and costs ``D / (1 - e)`` (``e`` capped at 0.9).
* **What the students earned**: at each delivery the school reports the damage and the ticks the
  student needed since its previous delivery to every teacher it followed
  (:meth:`Earnings.observe`); the advertisement moves from the prior to the running means of
  those reports (weight ``n / (n + PRIOR_DELIVERIES)`` after ``n`` reports, running means with
  rate ``EARNINGS_RATE``).

A student choosing among teachers weighs each by ``trust * expected_reward / expected_ticks``
(:class:`~edlc.teachers.school.School`): the reward per tick it can expect.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from edlc.teachers.plan import Plan
from edlc.teachers.school_kernels import (
    EARNINGS_RATE,
    PRIOR_DELIVERIES,
    advert_numbers,
    advert_rate,
    observe_earnings,
)

__all__ = [
    "EARNINGS_RATE",
    "PRIOR_DELIVERIES",
    "Advert",
    "Advertiser",
    "Earnings",
    "advertise",
    "round_trip_hops",
]


@dataclass(frozen=True)
class Advert:
    """What a teacher promises for one delivery (home -> site -> home).

    Attributes:
        expected_reward: Net reward (pick-up + drop-off - damage).
        expected_damage: Movement cost.
        expected_ticks: Ticks.
    """

    expected_reward: float
    expected_damage: float
    expected_ticks: float

    @property
    def rate(self) -> float:
        """Expected net reward per tick (at least 0)."""
        return float(advert_rate(self.expected_reward, self.expected_ticks))


class Earnings:
    """Running means of the damage and ticks per delivery that a teacher's students reported."""

    def __init__(self) -> None:
        self.count = 0
        self.damage = 0.0
        self.ticks = 0.0

    def observe(self, damage: float, ticks: float) -> None:
        """One delivery: the student's movement cost and ticks since its previous delivery."""
        count, self.damage, self.ticks = observe_earnings(
            self.count, self.damage, self.ticks, float(damage), float(ticks)
        )
        self.count = int(count)

    def to_arrays(self, prefix: str = "earnings.") -> dict[str, Any]:
        """A flat snapshot (for teacher ``state_dict``)."""
        return {
            f"{prefix}count": self.count,
            f"{prefix}damage": self.damage,
            f"{prefix}ticks": self.ticks,
        }

    def load_arrays(self, state: Mapping[str, Any], prefix: str = "earnings.") -> None:
        """Restore :meth:`to_arrays` (absent keys: no reports yet, as in older snapshots)."""
        self.count = int(np.asarray(state.get(f"{prefix}count", 0)).item())
        self.damage = float(np.asarray(state.get(f"{prefix}damage", 0.0)).item())
        self.ticks = float(np.asarray(state.get(f"{prefix}ticks", 0.0)).item())


def round_trip_hops(plan: Plan) -> float:
    """Mean number of hops of the plan's round trips home -> site -> home (``inf`` if none)."""
    n = plan.n_nodes
    home = plan.home
    hops = []
    for k, site in enumerate(plan.sites.tolist(), start=1):
        out = _hops(plan.next_hop[k], home, site, n)
        back = _hops(plan.next_hop[0], site, home, n)
        hops.append(out + back)
    finite = [h for h in hops if np.isfinite(h)]
    return float(np.mean(finite)) if finite else float("inf")


def _hops(next_hop: np.ndarray, start: int, goal: int, n: int) -> float:
    node, count = start, 0
    while node != goal:
        node = int(next_hop[node])
        count += 1
        if node < 0 or count > n:
            return float("inf")
    return float(count)


def advertise(
    plan: Plan, epsilon: float, hops: float, earnings: Earnings, promise: float = 1.0
) -> Advert:
    """The advertisement of a teacher whose plan is ``plan`` (see the module docstring).

    Args:
        plan: The teacher's current plan (its ``expected_reward`` and ``expected_damage``).
        epsilon: The exploration rate the teacher asks for now.
        hops: :func:`round_trip_hops` of the plan.
        earnings: What its students reported.
        promise: The teacher's inflation of its promises (1: honest; see
            :class:`~edlc.teachers.braggart.BraggartTeacher`).

    The arithmetic is :func:`~edlc.teachers.school_kernels.advert_numbers`, the compiled
    school's too.
    """
    reward, damage, ticks = advert_numbers(
        float(plan.expected_reward), float(plan.expected_damage), float(hops), float(epsilon),
        float(promise), earnings.count, earnings.damage, earnings.ticks,
    )  # fmt: skip
    return Advert(float(reward), float(damage), float(ticks))


class Advertiser:
    """A teacher's advertising: its :class:`Earnings` and the hops of its current plan (cached)."""

    def __init__(self) -> None:
        self.earnings = Earnings()
        self._plan: Plan | None = None
        self._hops = float("inf")

    def hops(self, plan: Plan) -> float:
        """:func:`round_trip_hops` of ``plan`` (computed once per plan)."""
        if plan is not self._plan:
            self._plan, self._hops = plan, round_trip_hops(plan)
        return self._hops

    def advert(self, plan: Plan, epsilon: float, promise: float = 1.0) -> Advert:
        """The advertisement for ``plan`` at ``epsilon`` (see :func:`advertise`)."""
        return advertise(plan, epsilon, self.hops(plan), self.earnings, promise)
