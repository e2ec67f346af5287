"""The ``[physics]`` table of a scenario: :class:`PhysicsParams`, strict, with one-line errors.

The scenario model checks the table when a scenario is loaded (whatever its ``world``), like every
other key: no strings or booleans for numbers, finite floats, bounded values. The physics world
(:mod:`edlc.sim.worlds.physics`) reads the settings from here.

Units: lengths are graph units (node coordinates lie in ``[0, size]^2``), times are physics seconds
(``dt``) or ticks. One tick spans ``substeps`` physics steps of ``dt`` seconds, so a robot's
velocity in the physics engine is ``speed / (substeps * dt)`` units per second.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from edlc.sim.scenario.messages import BOUNDS, MESSAGES

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.sim.scenario.model import Scenario

__all__ = ["MAX_LENGTH", "MAX_TIMEOUT_TICKS", "MIN_DT", "PhysicsParams"]

MAX_LENGTH = float(2**31)
"""Largest robot radius, corridor width, arrival radius and speed (graph units): the side of the
largest world (``size <= 2**31``)."""
MIN_DT = 1e-6
"""Shortest physics step (seconds)."""
MAX_TIMEOUT_TICKS = 1_000_000
"""Most ticks a move may drive (the most ticks of an episode)."""


def _number(value: Any) -> str:
    """A bound as people write it: ``0``, ``1000000``, ``2147483648``, ``1e-06``."""
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e16:
        return str(int(value))
    return f"{value:g}" if isinstance(value, float) else str(value)


class PhysicsParams(BaseModel):
    """Settings of the pymunk physics world (``Scenario.physics``; all optional).

    Attributes:
        dt: Physics step in seconds.
        substeps: Physics steps per tick (one tick spans ``substeps * dt`` physics seconds).
        robot_radius: Radius of a robot's circle, in graph units.
        speed: Cruise speed in graph units per tick (a free edge of length L takes ~L/speed ticks).
        corridor_width: Width of an edge's corridor; robots keep right, in a lane
            ``corridor_width / 4`` off the centre line, so oncoming traffic passes.
        arrival_radius: A robot has reached its target node within this distance of it
            (``None``: ``corridor_width / 2``).
        timeout_ticks: A move still driving after this many ticks fails.
        collisions: Robot-robot contacts (``False``: robots pass through each other; walls stay).
        iterations: Solver iterations per physics step (pymunk ``Space.iterations``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    dt: float = Field(1.0 / 60.0, ge=MIN_DT, le=1.0)
    substeps: int = Field(60, ge=1, le=10_000)
    robot_radius: float = Field(2.5, gt=0, le=MAX_LENGTH)
    speed: float = Field(50.0, gt=0, le=MAX_LENGTH)
    corridor_width: float = Field(10.0, gt=0, le=MAX_LENGTH)
    arrival_radius: float | None = Field(None, gt=0, le=MAX_LENGTH)
    timeout_ticks: int = Field(30, ge=1, le=MAX_TIMEOUT_TICKS)
    collisions: bool = True
    iterations: int = Field(10, ge=1, le=1000)

    @model_validator(mode="after")
    def _consistent(self) -> PhysicsParams:
        if self.corridor_width < 2 * self.robot_radius:
            raise ValueError(
                f"corridor_width: must be >= 2 * robot_radius ({2 * self.robot_radius:g})"
            )
        return self

    @property
    def arrival(self) -> float:
        """The arrival radius actually used."""
        return self.corridor_width / 2 if self.arrival_radius is None else self.arrival_radius

    @property
    def lane_offset(self) -> float:
        """Distance of the keep-right lane from an edge's centre line."""
        return self.corridor_width / 4

    @property
    def step_distance(self) -> float:
        """Distance a free robot covers in one physics step (``speed / substeps``)."""
        return self.speed / self.substeps

    @property
    def velocity(self) -> float:
        """Cruise speed in graph units per physics second."""
        return self.speed / (self.substeps * self.dt)

    @classmethod
    def problems(cls, data: Mapping[str, Any]) -> list[str]:
        """What is wrong with a ``physics`` table: ``["substeps: must be an integer", ...]``.

        Empty when the table is valid.
        """
        try:
            cls.model_validate(dict(data))
        except ValidationError as exc:
            parts = []
            for err in exc.errors():
                loc = ".".join(str(p) for p in err["loc"])
                kind, ctx = err["type"], err.get("ctx", {})
                if kind in BOUNDS:
                    bound = next(iter(ctx.values()))
                    text = _number(bound)
                    msg = f"must be {BOUNDS[kind]} {text}"
                elif kind == "value_error":
                    msg = str(err["msg"]).removeprefix("Value error, ")
                    field, _, rest = msg.partition(": ")
                    if rest and field.isidentifier():
                        loc, msg = field, rest
                else:
                    msg = MESSAGES.get(kind, str(err["msg"]))
                parts.append(f"{loc}: {msg}" if loc else msg)
            return parts
        return []

    @classmethod
    def parse(cls, data: Mapping[str, Any], source: str = "scenario") -> PhysicsParams:
        """Validate a ``physics`` table; problems become one :class:`ScenarioError` line.

        Args:
            data: The table (e.g. ``Scenario.physics``).
            source: Label that starts the message (the scenario's name).

        Raises:
            ScenarioError: e.g. ``paper-static: physics.speed: must be > 0``.
        """
        problems = cls.problems(data)
        if problems:
            from edlc.sim.scenario.model import ScenarioError

            raise ScenarioError("; ".join(f"{source}: physics.{p}" for p in problems))
        return cls.model_validate(dict(data))

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> PhysicsParams:
        """The physics settings of a scenario (validated)."""
        return cls.parse(scenario.physics, scenario.name)
