"""The teacher protocol and the statistics a teacher reports per episode.

A teacher lives at home. Students hand it their samples (:meth:`Teacher.learn`) whenever they
visit, and take its current :meth:`Teacher.plan`. The run loop calls :meth:`Teacher.begin_episode`
at the start of every episode (the teacher folds the samples received so far into its model,
recomputes its plan and epsilon) and :meth:`Teacher.end_episode` at its end, and
:meth:`Teacher.begin_tick` at every tick (a teacher may replan within an episode). What a teacher
promises a student (:meth:`Teacher.advertise`) comes from its plan, its exploration and what its
students earned (:meth:`Teacher.observe_delivery`; see :mod:`edlc.teachers.advert`).
``state_dict`` / ``load_state_dict`` snapshot a teacher as a flat dict of numpy arrays and
scalars (``np.savez``-friendly) for the registry. A :class:`TeacherSource` (the registry, or a
recording's attached teachers) resolves ``name@version`` specs; it is passed down to
:func:`~edlc.teachers.factory.build_teacher`, never opened from here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from edlc.errors import EdlcError
from edlc.sim.graph import NavGraph
from edlc.sim.rescue.samples import Samples
from edlc.teachers.advert import Advert, Advertiser
from edlc.teachers.plan import Plan

__all__ = [
    "QUIET_FOREVER",
    "SteadyTeacher",
    "Teacher",
    "TeacherError",
    "TeacherSource",
    "UpdateStats",
    "scalar",
]

QUIET_FOREVER = 1 << 62
""":meth:`SteadyTeacher.quiet_ticks` of a teacher that never plans within an episode."""


class TeacherError(EdlcError):
    """A teacher snapshot does not fit the teacher it is loaded into."""


@dataclass(frozen=True)
class UpdateStats:
    """What one model update (at an episode start) saw and did.

    Attributes:
        episode: The episode whose start triggered the update.
        n_samples: Samples folded in.
        n_moves: Of those, successful moves.
        n_failures: Of those, failed (missing) hops.
        n_new_edges: Edges added to the model (discovered by students).
        n_deleted_edges: Edges removed from the model (reported missing).
        model_error: The original's update ratio: ``sum |observed - predicted| / sum |predicted|``
            over the moves on edges the model knew, ``inf`` if any failure or unknown edge was
            reported, ``nan`` without samples.
        epsilon: Epsilon after the update.
    """

    episode: int
    n_samples: int
    n_moves: int
    n_failures: int
    n_new_edges: int
    n_deleted_edges: int
    model_error: float
    epsilon: float

    def to_dict(self) -> dict[str, Any]:
        """The stats as a plain dict."""
        return asdict(self)


def scalar(value: Any) -> Any:
    """Unwrap a 0-d numpy array (as ``np.load`` returns scalars) into a Python value."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value.item()
    if isinstance(value, np.generic):
        return value.item()
    return value


@runtime_checkable
class Teacher(Protocol):
    """What the run loop and the students need from a teacher."""

    @property
    def name(self) -> str:
        """The teacher's name (unique within a run)."""
        ...

    @property
    def epsilon(self) -> float:
        """The exploration rate the teacher currently asks for."""
        ...

    @property
    def model_error(self) -> float:
        """The model error measured at the last update (see :class:`UpdateStats`)."""
        ...

    @property
    def model(self) -> NavGraph:
        """The teacher's current model of the world."""
        ...

    @property
    def last_update(self) -> UpdateStats | None:
        """Statistics of the last :meth:`begin_episode`, ``None`` before the first."""
        ...

    def plan(self) -> Plan:
        """The current plan (the same object until the next recompute)."""
        ...

    def learn(self, samples: Samples) -> None:
        """Receive samples from a student (kept until the next :meth:`begin_episode`)."""
        ...

    def begin_episode(self, episode: int) -> None:
        """Fold the pending samples into the model, recompute the plan and epsilon."""
        ...

    def end_episode(self) -> None:
        """Hook at the end of an episode."""
        ...

    def begin_tick(self) -> bool:
        """Hook at the start of every tick; ``True`` if the teacher made a new plan."""
        ...

    def advertise(self) -> Advert:
        """What following the teacher is worth per delivery now (:mod:`edlc.teachers.advert`)."""
        ...

    def observe_delivery(self, damage: float, ticks: float) -> None:
        """A student who followed the teacher delivered: its damage and ticks since the last."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """A snapshot as a flat dict of numpy arrays and scalars."""
        ...

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a snapshot made by :meth:`state_dict`."""
        ...


@runtime_checkable
class TeacherSource(Protocol):
    """Where ``name@version`` teacher specs come from.

    :class:`edlc.lifecycle.registry.Registry` is one, and so is
    :class:`edlc.teachers.attached.AttachedTeachers` (a recording's own teacher artifacts).
    """

    def load_teacher(self, spec: str) -> Teacher:
        """The teacher named by ``spec`` (``name@version`` or ``name@alias``)."""
        ...


@runtime_checkable
class SteadyTeacher(Teacher, Protocol):
    """A teacher the compiled school can run many ticks without calling (the built-in ones).

    Between its plans such a teacher only collects samples (:meth:`Teacher.learn`, which the
    compiled school defers to the end of the ticks it runs) and its students' earnings (kept in
    its :attr:`advertiser`, which the compiled school reads and writes back), and advertises by
    :func:`~edlc.teachers.advert.advertise` of :meth:`advert_inputs`.
    """

    @property
    def advertiser(self) -> Advertiser:
        """Its advertising (the students' earnings; the round trips of its plan)."""
        ...

    def quiet_ticks(self) -> int:
        """How many of the next :meth:`Teacher.begin_tick` calls surely make no plan."""
        ...

    def skip_ticks(self, n: int) -> None:
        """Count ``n`` ticks begun that made no plan, as ``n`` ``begin_tick`` calls would."""
        ...

    def advert_inputs(self) -> tuple[Plan, float, float]:
        """``(plan, epsilon, promise)``: what :meth:`Teacher.advertise` is computed from."""
        ...
