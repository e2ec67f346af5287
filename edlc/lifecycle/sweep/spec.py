"""Sweep specs: a TOML file naming a grid of runs, validated, expanded into named points.

A spec (see ``docs/sweeps.md``)::

    output = "../../sweeps/paper-seeds"     # relative to the spec file's folder, or absolute
    [grid]                                  # the cross product of these lists
    scenario = ["paper-static", "paper-catastrophic"]
    seed = [0, 1, 2]
    teacher = ["oracle", "dp"]              # one swarm per entry; "oracle,dp" = both in one run
    "channel.noise" = [0, 0.05]             # any dotted scenario parameter
    [overrides]                             # fixed scenario parameters of every point
    episodes = 20
    [[points]]                              # explicit extra points
    scenario = "small"
    teacher = "dp"
    robots = 3

:func:`load_sweep` reads and checks the spec (errors are one :class:`SweepError` line naming the
file and the field) and expands it into :class:`SweepPoint` objects. Each point has a stable,
filesystem-safe name built from its own parameters (``paper-static__teacher-dp__seed-0``). A
point is plain data (picklable): the base scenario is resolved here, once, so a worker needs
neither the spec nor the scenario files; the scenario parameters are validated by the worker,
so a point with an invalid value fails alone.
"""

from __future__ import annotations

import difflib
import itertools
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, ValidationError, field_validator

from edlc.errors import EdlcError
from edlc.lifecycle.sweep.point import SPECIAL_KEYS, SweepPoint, point_name

__all__ = [
    "MAX_POINTS",
    "Sweep",
    "SweepError",
    "SweepPoint",
    "SweepSpec",
    "load_sweep",
    "point_name",
]

MAX_POINTS = 10_000
"""Most points a sweep spec may have (its grid's cross product and its ``[[points]]``). Each is a
whole run (seconds to hours); a larger study is several specs."""
MAX_DEPTH = 32
"""Most levels of nested tables and arrays in a spec (a valid one has 4)."""


class SweepError(EdlcError):
    """A sweep spec is invalid, or a sweep cannot run (one-line message)."""


class SweepSpec(BaseModel):
    """The validated content of a sweep TOML file (before expansion).

    Attributes:
        output: Output folder (relative to the spec file's folder, or absolute).
        description: Free text.
        scenario: Scenario of points that do not set one (preset name or ``.toml`` path).
        teacher: Teacher spec of points that do not set one (``dp``, ``oracle,dp``, ...).
        mix: Default of ``mix`` (one swarm choosing among all teachers of a point).
        engine: Engine of every run (``auto``, ``compiled``, ``batched``, ``reference``).
        trace_xbt: Record every XBT node visit.
        design: XBT design file of every run (default: the bundled rescue tree).
        grid: Parameter -> list of values; the points are their cross product.
        overrides: Fixed dotted scenario parameters of every point.
        points: Explicit extra points (tables of parameter -> value).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    output: str
    description: str = ""
    scenario: str = "paper-static"
    teacher: str = "dp"
    mix: bool = False
    engine: Literal["auto", "compiled", "batched", "reference"] = "auto"
    trace_xbt: bool = False
    design: str | None = None
    grid: dict[str, list[Any]] = {}
    overrides: dict[str, Any] = {}
    points: list[dict[str, Any]] = []

    @field_validator("grid", "overrides", mode="before")
    @classmethod
    def _flatten_tables(cls, value: Any) -> Any:
        return _flatten(value) if isinstance(value, dict) else value

    @field_validator("points", mode="before")
    @classmethod
    def _flatten_points(cls, value: Any) -> Any:
        if isinstance(value, list):
            return [_flatten(v) if isinstance(v, dict) else v for v in value]
        return value

    @field_validator("grid")
    @classmethod
    def _check_grid(cls, grid: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for key, values in grid.items():
            if not values:
                raise ValueError(f"grid.{key}: must not be empty")
            if key not in SPECIAL_KEYS:  # a scenario parameter: its name once, its values later
                _check_scenario_key(f"grid.{key}", key)
                continue
            for value in values:
                _check_param(f"grid.{key}", key, value)
        return grid

    @field_validator("overrides")
    @classmethod
    def _check_overrides(cls, overrides: dict[str, Any]) -> dict[str, Any]:
        for key in overrides:
            if key in SPECIAL_KEYS and key != "seed":
                raise ValueError(
                    f"overrides.{key}: not a scenario parameter (put it in [grid] "
                    "or at the top level)"
                )
            _check_param(f"overrides.{key}", key, None)
        return overrides

    @field_validator("points")
    @classmethod
    def _check_points(cls, points: list[dict[str, Any]]) -> list[dict[str, Any]]:
        for i, point in enumerate(points):
            for key, value in point.items():
                _check_param(f"points.{i}.{key}", key, value)
        return points


@dataclass(frozen=True)
class Sweep:
    """A loaded sweep: where its spec is, where its outputs go, and its points in order."""

    spec_path: Path
    spec: SweepSpec
    output: Path
    points: tuple[SweepPoint, ...]

    def path(self, point: SweepPoint) -> Path:
        """The MCAP file of a point."""
        return self.output / f"{point.name}.mcap"


# ---------------------------------------------------------------------------- checks
def _flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            out.update(_flatten(value, dotted + "."))
        else:
            out[dotted] = value
    return out


def _check_param(where: str, key: str, value: Any) -> None:
    """Check a parameter name (and, for the special keys, its value type)."""
    if key == "scenario":
        if not isinstance(value, str) or not value:
            raise ValueError(f"{where}: must be a preset name or a .toml path")
    elif key == "teacher":
        if not isinstance(value, str) or not value.strip(" ,"):
            raise ValueError(f'{where}: must be a teacher spec such as "dp" or "oracle,dp"')
    elif key == "mix":
        if not isinstance(value, bool):
            raise ValueError(f"{where}: must be true or false")
    elif key == "seed":
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, int) or value < 0
        ):
            raise ValueError(f"{where}: must be an integer >= 0")
    else:
        _check_scenario_key(where, key)


def _check_scenario_key(where: str, key: str) -> None:
    from pydantic import BaseModel as Model

    from edlc.sim.scenario import Scenario
    from edlc.sim.scenario.physics import PhysicsParams

    model: type[Model] | None = Scenario
    for depth, part in enumerate(key.split(".")):
        if model is None:
            return  # inside a list (damage.0...): checked with the point's scenario
        fields = model.model_fields
        if part not in fields:
            names = list(fields) + (list(SPECIAL_KEYS) if depth == 0 else [])
            close = difflib.get_close_matches(part, names, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"{where}: {key!r} is not a scenario parameter{hint}")
        annotation = fields[part].annotation
        model = (
            annotation if isinstance(annotation, type) and issubclass(annotation, Model) else None
        )
        if depth == 0 and part == "physics":
            model = PhysicsParams  # a plain table in the scenario, checked with this model


_MESSAGES = {
    "list_type": "must be a list of values",
    "dict_type": "must be a table",
    "string_type": "must be a string",
    "bool_type": "must be true or false",
    "bool_parsing": "must be true or false",
}


def _one_line_errors(exc: ValidationError, source: str) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"])
        msg = str(err["msg"]).removeprefix("Value error, ")
        if err["type"] == "value_error":
            parts.append(f"{source}: {msg}")
        elif err["type"] == "extra_forbidden":
            parts.append(f"{source}: {loc}: unknown field")
        elif err["type"] == "missing":
            parts.append(f"{source}: {loc}: required")
        elif err["type"] == "literal_error":
            parts.append(f"{source}: {loc}: must be one of {err.get('ctx', {}).get('expected')}")
        elif err["type"] in _MESSAGES:
            parts.append(f"{source}: {loc}: {_MESSAGES[err['type']]}")
        else:
            parts.append(f"{source}: {loc}: {msg.lower()}")
    return "; ".join(" ".join(p.split()) for p in parts)


# ---------------------------------------------------------------------------- loading
def load_sweep(
    path: str | Path,
    output: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Sweep:
    """Read, check and expand a sweep spec; every point is validated before anything runs.

    Args:
        path: The spec (``.toml``).
        output: Output folder instead of the spec's ``output`` (relative to the current
            folder, like any command-line path).
        overrides: Dotted scenario parameters for every point, over the spec's ``[overrides]``
            (e.g. ``edlc sweep --set``); a point's own grid values still win.

    Returns:
        The sweep: the grid's points in cross-product order, then the ``[[points]]``.

    Raises:
        SweepError: Unreadable or invalid spec, unknown scenario or design, duplicate points, or
            a point whose run configuration is invalid (all points are checked up front).
    """
    import tomllib

    path = Path(path)
    label = path.name
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError(f"{path}: no such sweep spec") from None
    except IsADirectoryError:
        raise SweepError(f"{path}: is a folder, not a sweep spec") from None
    except UnicodeDecodeError:
        raise SweepError(f"{label}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{label}: invalid TOML: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise SweepError(f"{label}: invalid TOML: nested too deeply") from None
    _check_depth(data, label)
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise SweepError(_one_line_errors(exc, label)) from None
    if overrides:
        spec = spec.model_copy(update={"overrides": {**spec.overrides, **overrides}})
    _check_size(spec, label)
    folder = path.resolve().parent
    if output is not None:
        output = Path(output).expanduser().resolve()
    else:
        output = Path(spec.output).expanduser()
        output = output if output.is_absolute() else (folder / output)
    points = tuple(_expand(spec, folder, label))
    _check_points(points, label)
    return Sweep(path, spec, Path(_normalise(output)), points)


def _check_depth(data: Any, label: str) -> None:
    from edlc.sim.scenario import ScenarioError
    from edlc.sim.scenario.model import check_depth

    try:
        check_depth(data, label, MAX_DEPTH)
    except ScenarioError as exc:
        raise SweepError(str(exc)) from None


def _check_size(spec: SweepSpec, label: str) -> None:
    """Refuse more than :data:`MAX_POINTS` points before the cross product is built."""
    grid = math.prod(len(values) for values in spec.grid.values())
    total = grid + len(spec.points)
    if total > MAX_POINTS:
        parts = []
        if spec.grid:
            parts.append("grid " + " x ".join(f"{k} {len(v):,}" for k, v in spec.grid.items()))
        if spec.points:
            parts.append(f"{len(spec.points):,} [[points]]")
        raise SweepError(
            f"{label}: {total:,} points ({' + '.join(parts)}): at most {MAX_POINTS:,} points "
            "a sweep; split it into several specs"
        )


def _check_points(points: tuple[SweepPoint, ...], label: str) -> None:
    """Build every point's run configuration now: a bad point fails the sweep before any run."""
    problems = []
    for point in points:
        try:
            point.config()
        except EdlcError as exc:
            problems.append(f"point {point.name}: {exc}")
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise SweepError(
            f"{label}: {len(problems)} of {len(points)} points are invalid, nothing was run: "
            f"{problems[0]}{more}"
        )


def _normalise(path: Path) -> str:
    return os.path.normpath(path)


def _expand(spec: SweepSpec, folder: Path, label: str) -> list[SweepPoint]:
    design = _design_text(spec, folder, label)
    axes = list(spec.grid.items())
    keyed: list[tuple[str, dict[str, Any]]] = []
    for combo in itertools.product(*(values for _, values in axes)):
        keyed.append(("grid", dict(zip((k for k, _ in axes), combo, strict=True))))
    keyed.extend((f"points.{i}", dict(p)) for i, p in enumerate(spec.points))
    bases: dict[str, tuple[str, dict[str, Any]]] = {}
    points: list[SweepPoint] = []
    seen: dict[str, tuple[str, SweepPoint]] = {}
    for where, keys in keyed:
        source = str(keys.get("scenario", spec.scenario))
        if source not in bases:
            field_name = "grid.scenario" if "scenario" in spec.grid else "scenario"
            bases[source] = _resolve_scenario(source, folder, label, field_name)
        scenario, base = bases[source]
        teachers = tuple(
            t.strip() for t in str(keys.get("teacher", spec.teacher)).split(",") if t.strip()
        )
        if not teachers:
            raise SweepError(f"{label}: {where}.teacher: no teacher given")
        params = {k: v for k, v in keys.items() if k not in SPECIAL_KEYS}
        point = SweepPoint(
            name=point_name(scenario, teachers, keys),
            scenario=scenario,
            teachers=teachers,
            mix=bool(keys.get("mix", spec.mix)),
            seed=keys.get("seed"),
            params=params,
            overrides=dict(spec.overrides),
            base=base,
            engine=spec.engine,
            trace_xbt=spec.trace_xbt,
            design=design,
        )
        if point.name in seen:
            other_where, other = seen[point.name]
            if other == point:
                continue  # an explicit point that repeats a grid point
            raise SweepError(
                f"{label}: {where} and {other_where} have the same name "
                f"{point.name!r} but different parameters"
            )
        seen[point.name] = (where, point)
        points.append(point)
    return points


def _resolve_scenario(
    source: str, folder: Path, label: str, where: str
) -> tuple[str, dict[str, Any]]:
    from edlc.sim.scenario import ScenarioError, load_scenario
    from edlc.sim.scenario.presets import PRESETS

    if source in PRESETS or (not source.endswith(".toml") and not (folder / source).exists()):
        target: str | Path = source  # a preset, or an unknown name: load_scenario says which
        name = source
    else:
        target = Path(source).expanduser()
        target = target if target.is_absolute() else folder / target
        name = Path(source).stem
    try:
        scenario = load_scenario(target)
    except ScenarioError as exc:
        raise SweepError(f"{label}: {where}: {exc}") from None
    return name, scenario.to_dict()


def _design_text(spec: SweepSpec, folder: Path, label: str) -> str | None:
    if spec.design is None:
        return None
    from edlc.xbt.io import dump, load

    path = Path(spec.design).expanduser()
    path = path if path.is_absolute() else folder / path
    try:
        return dump(load(path), "json")
    except (EdlcError, OSError) as exc:
        raise SweepError(f"{label}: design: {' '.join(str(exc).split())}") from None
