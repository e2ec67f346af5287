"""The Python face: what ``import edlc`` gives a notebook (``edlc.simulate``, ``edlc.fork``).

The other names of the face are the library's own (``edlc.read_run`` is
:func:`edlc.record.read_run`, ``edlc.load_scenario`` is :func:`edlc.sim.scenario.load_scenario`,
...); ``edlc/__init__.py`` loads each one when first asked for. ``docs/python.md`` walks through
them (a test runs it).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from edlc.errors import EdlcError
from edlc.experiment import EpisodeResult, RunConfig, RunResult, run
from edlc.experiment.fork import ForkChanges, ForkResult
from edlc.experiment.fork import fork as fork_run
from edlc.sim.scenario import Scenario, load_scenario

__all__ = ["default_path", "fork", "simulate"]


def default_path(scenario: str, teachers: Sequence[str], seed: int, mix: bool = False) -> Path:
    """``runs/<scenario>-<teachers>-s<seed>.mcap``, the path ``edlc simulate`` writes by default.

    Example:
        >>> default_path("small", ["dp"], 0)
        PosixPath('runs/small-dp-s0.mcap')
    """
    label = "+".join(t.replace("@", "_") for t in teachers) + ("-mix" if mix else "")
    return Path("runs") / f"{scenario}-{label}-s{seed}.mcap"


def _registry(specs: Sequence[str], registry: Any) -> Any:
    if registry is not None and not isinstance(registry, str | os.PathLike):
        return registry
    if not any("@" in s for s in specs) and registry is None:
        return None
    from edlc.lifecycle.registry import open_registry

    return open_registry(None if registry is None else Path(registry))


def simulate(
    scenario: str | os.PathLike[str] | Scenario | RunConfig = "paper-static",
    *,
    teachers: str | Sequence[str] = ("dp",),
    out: str | os.PathLike[str] | None = None,
    record: bool = True,
    overrides: Mapping[str, Any] | None = None,
    mix: bool = False,
    engine: str = "auto",
    registry: Any = None,
    progress: Callable[[EpisodeResult], None] | None = None,
    **keys: Any,
) -> RunResult:
    """Run a scenario and record it, as ``edlc simulate`` does.

    Args:
        scenario: A preset name (``"small"``, ``"paper-catastrophic"``, ...), a scenario file,
            a :class:`~edlc.sim.scenario.Scenario`, or a whole
            :class:`~edlc.experiment.RunConfig` (then ``teachers``, ``mix``, ``engine`` and
            the overrides must be left as they are).
        teachers: Teacher specs (``"dp"``, ``"oracle,dp-red"``, ``["dp", "NAME@VERSION"]``).
        out: The MCAP file (default ``runs/<scenario>-<teachers>-s<seed>.mcap``).
        record: ``False``: run without recording (no file, no recorder: ``result.path`` is
            ``None``).
        overrides: Dotted scenario keys, e.g. ``{"damage.0.after_episode": 3}``.
        mix: One swarm shared by all the teachers (else one swarm per teacher).
        engine: ``auto``, ``compiled``, ``batched`` or ``reference`` (the same bytes).
        registry: Where ``NAME@VERSION`` teachers come from: a registry, or its folder (default
            ``./.edlc/registry``, opened only for such teachers).
        progress: Called after every episode.
        **keys: Top-level scenario keys (``episodes=2``, ``robots=10``, ``seed=3``, ...).

    Returns:
        The :class:`~edlc.experiment.RunResult`: ``path``, ``episodes``, ``rewards(name)``.

    Raises:
        EdlcError: A bad scenario, override or teacher (one line saying what).

    Example:
        >>> import edlc
        >>> result = edlc.simulate("small", episodes=2, out="runs/try.mcap")  # doctest: +SKIP
        >>> result.path, result.rewards("dp")  # doctest: +SKIP
        (PosixPath('runs/try.mcap'), [...])
    """
    from edlc.teachers.factory import parse_teacher_list

    if isinstance(scenario, RunConfig):
        if keys or overrides or mix or engine != "auto" or teachers != ("dp",):
            raise EdlcError(
                "simulate(RunConfig): the config says the teachers, mix, engine and scenario; "
                "give a scenario (a name, file or Scenario) to change them"
            )
        config = scenario
        name = config.scenario.name
    else:
        values = {**keys, **dict(overrides or {})}
        if isinstance(scenario, Scenario):
            sc = scenario.with_overrides(values) if values else scenario
            name = sc.name
        else:
            sc = load_scenario(scenario if isinstance(scenario, str) else Path(scenario), values)
            text = str(scenario)
            name = Path(text).stem if text.endswith(".toml") else text
        specs = [teachers] if isinstance(teachers, str) else list(teachers)
        config = RunConfig(
            scenario=sc,
            teachers=tuple(parse_teacher_list(specs)),
            mix=mix,
            engine=engine,
        )
    if not record and out is not None:
        raise EdlcError("simulate(record=False) writes no file: give no out")
    target = None
    if record:
        target = out or default_path(name, config.teachers, config.scenario.seed, config.mix)
    return run(config, target, progress=progress, registry=_registry(config.teachers, registry))


def fork(
    parent: str | os.PathLike[str],
    at_tick: int,
    out: str | os.PathLike[str],
    *,
    teachers: str | Sequence[str] = (),
    design: str | os.PathLike[str] | None = None,
    overrides: Mapping[str, Any] | None = None,
    more_episodes: int = 0,
    registry: Any = None,
) -> ForkResult:
    """Fork a recorded run at a tick with other teachers, design or scenario keys.

    As ``edlc replay PARENT --fork-at TICK -o OUT``: the run is re-created to ``at_tick`` (from
    its nearest snapshot, checked against the parent) and continued with the changes.

    Args:
        parent: The recorded run.
        at_tick: The first tick with the changes.
        out: The fork's MCAP file.
        teachers: One spec per teacher of the parent (``"="`` keeps one), e.g. ``"oracle"``.
        design: An XBT design file for the rest of the run.
        overrides: Dotted scenario keys that may change mid-run (rewards, damage, channel...).
        more_episodes: Episodes added after the parent's last.
        registry: Where ``NAME@VERSION`` teachers of the changes come from (or its folder).

    Returns:
        The :class:`~edlc.experiment.fork.ForkResult` (``path``, ``describe()``).

    Raises:
        EdlcError: A bad tick or change, or a parent that is not a complete edlc run.

    Example:
        >>> import edlc
        >>> result = edlc.fork(
        ...     "runs/cat.mcap", 6250, "runs/cat-oracle.mcap", teachers="oracle"
        ... )  # doctest: +SKIP
        >>> result.describe()  # doctest: +SKIP
        'forked cat.mcap at tick 6250 (teachers oracle) -> runs/cat-oracle.mcap: ...'
    """
    from edlc.teachers.factory import parse_teacher_list
    from edlc.xbt.io import dump, load

    specs = [teachers] if isinstance(teachers, str) else list(teachers)
    parsed = tuple(parse_teacher_list(specs)) if specs else ()
    changes = ForkChanges(
        teachers=parsed,
        design=None if design is None else dump(load(Path(design)), "json"),
        overrides=dict(overrides or {}),
        more_episodes=more_episodes,
    )
    return fork_run(parent, at_tick, out, changes, registry=_registry(parsed, registry))
