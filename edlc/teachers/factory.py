"""Building teachers from their names on the command line or in a run's configuration.

A teacher spec is a kind (``oracle``, ``dp``) or, with a :class:`~edlc.teachers.base.TeacherSource`
(the registry of :mod:`edlc.lifecycle.registry`, or a recording's attached teachers),
``name@version`` / ``name@alias``. Every teacher of a run is rebuilt from its spec
and the run's seed, which is what makes a recording re-simulable.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from edlc.sim.graph import NavGraph
from edlc.teachers.base import Teacher, TeacherError, TeacherSource
from edlc.teachers.braggart import BraggartTeacher
from edlc.teachers.dp import DPTeacher, EpsilonSchedule
from edlc.teachers.oracle import OracleTeacher

__all__ = [
    "DP_PRESETS",
    "SCHEDULES",
    "TEACHER_KINDS",
    "DPPreset",
    "build_teacher",
    "parse_teacher_list",
]


@dataclass(frozen=True)
class DPPreset:
    """A named DP teacher: its epsilon schedule and when it replans.

    Attributes:
        schedule: The epsilon rule (its eagerness to exploit).
        replan_every: Replan within episodes every this many ticks (``None``: at episode starts).
        summary: One line for ``--help`` and ``docs/``.
    """

    schedule: EpsilonSchedule
    replan_every: int | None
    summary: str


DP_PRESETS: dict[str, DPPreset] = {
    "dp": DPPreset(
        EpsilonSchedule(),
        None,
        "the original code's DP teacher: eps <- min(0.8, 25 eps ratio^0.6) with the update "
        "ratio (infinite on any failure or new edge), pinned at 0.01 once reached",
    ),
    "dp-black": DPPreset(
        EpsilonSchedule(k=3.0, pin_at_floor=False, error="plan"),
        10,
        "the paper's black teacher, eager to exploit: eps <- clip(3 eps err^0.6, 0.01, 0.8) on "
        "the bounded plan error, and it replans every 10 ticks (not in the original code)",
    ),
    "dp-red": DPPreset(
        EpsilonSchedule(k=10.0, pin_at_floor=False, error="plan"),
        None,
        "the paper's red teacher, answers model error with exploration: "
        "eps <- clip(10 eps err^0.6, 0.01, 0.8) on the bounded plan error",
    ),
}
"""The DP teachers by name (see :class:`~edlc.teachers.dp.EpsilonSchedule`)."""

SCHEDULES: dict[str, EpsilonSchedule] = {name: p.schedule for name, p in DP_PRESETS.items()}
"""The epsilon schedule of each DP preset."""

TEACHER_KINDS: dict[str, str] = {
    "oracle": "the true map, epsilon 0, never learns (goes stale after damage)",
    **{name: p.summary for name, p in DP_PRESETS.items()},
    "braggart": "static teacher with the oracle's routes that promises 3x the reward it delivers",
}
"""Every built-in teacher kind with a one-line description."""


def parse_teacher_list(values: Sequence[str]) -> list[str]:
    """Split ``["oracle,dp", "dp"]``-style option values into a list of specs (order kept)."""
    specs = [part.strip() for value in values for part in value.split(",") if part.strip()]
    if not specs:
        raise TeacherError("no teacher given (expected e.g. --teacher dp or --teacher oracle,dp)")
    return specs


def build_teacher(
    spec: str,
    *,
    true_graph: NavGraph,
    teacher_map: NavGraph,
    pickup_reward: float,
    dropoff_reward: float,
    decision_ids: Sequence[str],
    source: TeacherSource | None = None,
) -> Teacher:
    """Build the teacher named by ``spec`` for a run.

    Args:
        spec: ``oracle``, ``dp``, or a registry reference ``name@ref``.
        true_graph: The real world at the start of the run (the oracle's map).
        teacher_map: The corrupted map learning teachers start from.
        pickup_reward: Reward of a pick-up (for expected rewards).
        dropoff_reward: Reward of a drop-off.
        decision_ids: XBT node ids that take the plan's next-hop table.
        source: Where ``name@ref`` specs come from (a registry, or a recording's attached
            teachers); the caller opens it.

    Raises:
        TeacherError: An unknown kind, or a ``name@ref`` spec without a ``source``.
    """
    decisions = tuple(decision_ids)
    if "@" in spec:
        if source is None:
            raise TeacherError(
                f"teacher {spec!r}: NAME@VERSION needs a registry (none was given to load it from)"
            )
        return source.load_teacher(spec)
    if spec == "oracle":
        return OracleTeacher(
            true_graph,
            name="oracle",
            pickup_reward=pickup_reward,
            dropoff_reward=dropoff_reward,
            decision_ids=decisions,
        )
    if spec in DP_PRESETS:
        preset = DP_PRESETS[spec]
        return DPTeacher(
            teacher_map,
            name=spec,
            schedule=preset.schedule,
            replan_every=preset.replan_every,
            pickup_reward=pickup_reward,
            dropoff_reward=dropoff_reward,
            decision_ids=decisions,
        )
    if spec == "braggart":
        return BraggartTeacher(
            true_graph,
            name="braggart",
            pickup_reward=pickup_reward,
            dropoff_reward=dropoff_reward,
            decision_ids=decisions,
        )
    known = ", ".join(TEACHER_KINDS)
    raise TeacherError(
        f"unknown teacher {spec!r} (known: {known}; or NAME@VERSION from the registry)"
    )
