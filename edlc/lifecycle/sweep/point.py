"""A sweep point: one run of a sweep as plain data, and its stable file name.

A :class:`SweepPoint` carries everything its run is a function of (the resolved base scenario,
the overrides, the teachers, the design), so it can be pickled to any worker; :meth:`config`
builds the :class:`~edlc.experiment.RunConfig` and validates the scenario parameters there, so
that a point with an invalid value fails alone. :func:`point_name` gives the point's name.
"""

from __future__ import annotations

import functools
import hashlib
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.experiment import RunConfig
    from edlc.xbt.io import Tree

__all__ = ["SPECIAL_KEYS", "SweepPoint", "point_name"]

SPECIAL_KEYS = ("scenario", "teacher", "mix", "seed")
"""Point parameters that are not dotted scenario parameters (``seed`` is both)."""

_NAME_LIMIT = 180


@dataclass(frozen=True)
class SweepPoint:
    """One run of a sweep: plain, picklable data; :meth:`config` builds its :class:`RunConfig`.

    Attributes:
        name: Stable, filesystem-safe name (the output file is ``<name>.mcap``).
        scenario: Scenario label (preset name or file stem).
        teachers: Teacher specs of the run.
        mix: One swarm choosing among all teachers.
        seed: The point's seed (``None``: the scenario's own seed).
        params: The point's dotted scenario parameters from the grid or ``[[points]]``.
        overrides: The spec's fixed ``[overrides]`` (point parameters win).
        base: The resolved base scenario (``Scenario.to_dict()``).
        engine: XBT engine.
        trace_xbt: Record XBT node visits.
        design: The XBT design as JSON text (``None``: the bundled rescue tree).
    """

    name: str
    scenario: str
    teachers: tuple[str, ...]
    mix: bool
    seed: int | None
    params: dict[str, Any] = field(default_factory=dict)
    overrides: dict[str, Any] = field(default_factory=dict)
    base: dict[str, Any] = field(default_factory=dict, repr=False)
    engine: str = "auto"
    trace_xbt: bool = False
    design: str | None = field(default=None, repr=False)

    @property
    def teacher(self) -> str:
        """The teacher specs as one comma list (``oracle,dp``)."""
        return ",".join(self.teachers)

    def scenario_overrides(self) -> dict[str, Any]:
        """All dotted overrides of the point's scenario: ``[overrides]``, then its own."""
        out = {**self.overrides, **self.params}
        if self.seed is not None:
            out["seed"] = self.seed
        return out

    def labels(self) -> dict[str, Any]:
        """The point's parameters as table columns (``scenario``, ``teacher``, ``mix``, ...)."""
        return {
            "scenario": self.scenario,
            "teacher": self.teacher,
            "mix": self.mix,
            "seed": self.seed,
            **self.params,
        }

    def config(self) -> RunConfig:
        """The run configuration.

        Raises:
            ScenarioError: A parameter value is invalid.
        """
        from edlc.experiment import RunConfig
        from edlc.sim.scenario.model import apply_overrides, validate_data

        # the base is a scenario's to_dict() (spec.py resolves it): the overrides go on a copy and
        # the result is validated once (what Scenario.with_overrides does, without validating and
        # dumping the base again for every point)
        overrides = self.scenario_overrides()
        data = _copy_along(self.base, overrides)
        apply_overrides(data, overrides)
        scenario = validate_data(data, str(self.base.get("name", "scenario")), set(overrides))
        extra: dict[str, Any] = {}
        if self.design is not None:
            extra["design"] = _design(self.design)
        return RunConfig(
            scenario=scenario,
            teachers=self.teachers,
            mix=self.mix,
            trace_xbt=self.trace_xbt,
            engine=self.engine,
            **extra,
        )


def _copy_along(base: dict[str, Any], dotted: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``base`` that setting the ``dotted`` keys in leaves ``base`` as it was.

    The tables and arrays on the keys' paths are copied; the rest is shared (validation reads it).
    """
    out = dict(base)
    for key in dotted:
        node: Any = out
        for part in str(key).split(".")[:-1]:
            index: Any = part
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    break  # apply_overrides reports it
                index = int(part)
            elif not isinstance(node, dict) or part not in node:
                break
            child = node[index]
            if isinstance(child, dict):
                child = dict(child)
            elif isinstance(child, list | tuple):
                child = list(child)
            else:
                break
            node[index] = child
            node = child
    return out


@functools.lru_cache(maxsize=8)
def _design(text: str) -> Tree:
    """A sweep's design (JSON text), parsed once per process (trees are immutable)."""
    from edlc.xbt.io import loads

    return loads(text, "json", filename="<sweep design>")


# ---------------------------------------------------------------------------- names
_UNSAFE = re.compile(r"[^A-Za-z0-9.+=-]+")


def _safe(value: Any) -> str:
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float) and value.is_integer():
        text = repr(value)  # 1.0 stays "1.0": distinct from the integer 1
    else:
        text = str(value)
    text = text.replace(",", "+").replace("@", "=")
    return _UNSAFE.sub("_", text).strip("_.") or "_"


def point_name(scenario: str, teachers: tuple[str, ...], keys: Mapping[str, Any]) -> str:
    """The stable file name of a point (without ``.mcap``).

    The scenario comes first, then ``teacher-<specs>``, ``mix-<bool>`` and the dotted parameters
    (sorted) that the point sets, then ``seed-<n>``: ``paper-static__teacher-dp__seed-0``. Names
    longer than 180 characters are cut and end in a digest of the full name.
    """
    parts = [_safe(scenario), f"teacher-{_safe(','.join(teachers))}"]
    if "mix" in keys:
        parts.append(f"mix-{_safe(keys['mix'])}")
    for key in sorted(k for k in keys if k not in SPECIAL_KEYS):
        parts.append(f"{_safe(key)}-{_safe(keys[key])}")
    if keys.get("seed") is not None:
        parts.append(f"seed-{_safe(keys['seed'])}")
    name = "__".join(parts)
    if len(name) > _NAME_LIMIT:
        digest = hashlib.sha256(name.encode()).hexdigest()[:12]
        name = f"{name[: _NAME_LIMIT - 14]}__{digest}"
    return name
