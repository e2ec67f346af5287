"""The per-tick tallies of a swarm (reward, deliveries and failures per teacher), as one kernel.

What :func:`~edlc.experiment.loop._step` adds up at every tick, for the episode summaries: each
robot's deciding teacher (the plan of its target's decision group), the tick's rewards summed per
deciding teacher in robot order (as ``np.bincount`` with weights does), and the drop-off and
failure events counted per deciding teacher.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from edlc._jit import njit
from edlc.codes import RewardKind

__all__ = ["Tallies", "tally_tick"]

_DROPOFF, _FAILURE = int(RewardKind.DROPOFF), int(RewardKind.FAILURE)

Array = np.ndarray[Any, Any]


class Tallies(NamedTuple):
    """The episode's tallies per deciding teacher (:class:`~edlc.experiment.parts.Swarm`).

    Indexed by the deciding teacher's local index + 1 (0: no teacher yet), ``(T + 1,)``.
    """

    ep_reward: Array
    """float64 the episode's reward per deciding teacher (updated)."""
    ep_deliveries: Array
    """int64 its drop-offs per deciding teacher (updated)."""
    ep_failures: Array
    """int64 its failures per deciding teacher (updated)."""
    sums: Array
    """Scratch: float64 the tick's reward per deciding teacher."""
    deciding: Array
    """Output: ``(N,)`` each robot's deciding teacher (local index, -1: none)."""


@njit
def _tally(teacher, target, reward, events, tallies):
    """Add one tick to ``tallies`` (:class:`Tallies`); ``events``: ``(robot, kind)`` columns."""
    ev_robot, ev_kind = events
    ep_reward, ep_deliveries, ep_failures, sums, deciding = tallies
    for b in range(sums.size):
        sums[b] = 0.0
    for i in range(target.size):
        d = teacher[i, 1 if target[i] > 0 else 0]
        deciding[i] = d
        sums[d + 1] += reward[i]
    for b in range(sums.size):
        ep_reward[b] += sums[b]
    for j in range(ev_robot.size):
        if ev_kind[j] == _DROPOFF:
            ep_deliveries[deciding[ev_robot[j]] + 1] += 1
        elif ev_kind[j] == _FAILURE:
            ep_failures[deciding[ev_robot[j]] + 1] += 1


def tally_tick(  # noqa: D417 (arguments described in groups)
    teacher: np.ndarray,
    target: np.ndarray,
    reward: np.ndarray,
    ev_robot: np.ndarray,
    ev_kind: np.ndarray,
    ep_reward: np.ndarray,
    ep_deliveries: np.ndarray,
    ep_failures: np.ndarray,
    sums: np.ndarray,
) -> np.ndarray:
    """Add one tick to the episode's tallies; return each robot's deciding teacher (local index).

    Args:
        teacher: int32 ``(N, GROUPS)`` whose plan each robot's groups follow (-1: none).
        target: Each robot's target (0: home, group 0; a site: group 1).
        reward: The tick's real reward of each robot.
        ev_robot, ev_kind: The tick's reward events (robot, kind).
        ep_reward: float64 ``(T + 1,)`` reward per deciding teacher (0: none yet), updated.
        ep_deliveries, ep_failures: int64 ``(T + 1,)`` counts per deciding teacher, updated.
        sums: float64 ``(T + 1,)`` scratch.
    """
    deciding = np.empty(target.size, teacher.dtype)
    _tally(
        teacher, target, reward, (ev_robot, ev_kind),
        (ep_reward, ep_deliveries, ep_failures, sums, deciding),
    )  # fmt: skip
    return deciding
