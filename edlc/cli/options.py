"""The options every command that builds a scenario shares: one vocabulary, one parser.

``--scenario/-s``, ``--robots``, ``--nodes``, ``--episodes``, ``--ticks``, ``--seed`` and the
repeatable ``--set KEY=VALUE`` (a dotted key into the scenario model, the value parsed as TOML:
``--set damage.0.after_episode=3 --set victims.dropoff_reward=5000``; a value that is not TOML is a
string) are declared here once, with their help panels, and turned into scenario overrides by
:func:`scenario_overrides`. A bad ``--set`` fails like a bad scenario file, in one line that names
it: ``error: --set victims.locate_p=2: victims.locate_p: must be <= 1``.
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import StrEnum
from typing import Annotated, Any

import typer

from edlc.errors import EdlcError

__all__ = [
    "EPISODES",
    "NODES",
    "OUTPUT",
    "PHYSICS",
    "QUIET",
    "ROBOTS",
    "SCENARIO",
    "SCENARIO_PANEL",
    "SEED",
    "SETS",
    "TEACHERS_PANEL",
    "TICKS",
    "Engine",
    "Format",
    "Gate",
    "OptionError",
    "World",
    "load_cli_scenario",
    "parse_sets",
    "scenario_overrides",
]

SCENARIO_PANEL = "Scenario"
TEACHERS_PANEL = "Teachers and design"
PHYSICS = "Physics world"
OUTPUT = "Output"


class OptionError(EdlcError):
    """A command-line value that is not what its option takes (one ``error:`` line)."""


class Engine(StrEnum):
    """``--engine``: every engine gives the same bits (``auto``: compiled wherever it applies)."""

    auto = "auto"
    compiled = "compiled"
    batched = "batched"
    reference = "reference"


class World(StrEnum):
    """``--world``: the discrete graph world or the pymunk physics world."""

    graph = "graph"
    physics = "physics"


class Gate(StrEnum):
    """``--gate`` of ``edlc cycle``: how a candidate teacher is judged before it is deployed."""

    off = "off"
    heldout = "heldout"
    fork = "fork"


class Format(StrEnum):
    """``--format`` of ``edlc scenario show``."""

    toml = "toml"
    json = "json"


SCENARIO = Annotated[
    str,
    typer.Option(
        "--scenario",
        "-s",
        help="Preset (edlc scenario list) or a scenario TOML file.",
        rich_help_panel=SCENARIO_PANEL,
    ),
]
ROBOTS = Annotated[
    int | None, typer.Option(help="Swarm size (robots).", rich_help_panel=SCENARIO_PANEL)
]
NODES = Annotated[int | None, typer.Option(help="Graph nodes.", rich_help_panel=SCENARIO_PANEL)]
EPISODES = Annotated[int | None, typer.Option(help="Episodes.", rich_help_panel=SCENARIO_PANEL)]
TICKS = Annotated[
    int | None, typer.Option(help="Ticks per episode.", rich_help_panel=SCENARIO_PANEL)
]
SEED = Annotated[
    int | None, typer.Option(help="Seed of the world and the run.", rich_help_panel=SCENARIO_PANEL)
]
SETS = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        metavar="KEY=VALUE",
        help="Set any scenario key (dotted, the value as TOML), e.g. --set "
        "damage.0.after_episode=3 --set victims.dropoff_reward=5000. Repeatable.",
        rich_help_panel=SCENARIO_PANEL,
        show_default=False,
    ),
]
QUIET = Annotated[
    bool, typer.Option("--quiet", "-q", help="No progress, no summary.", rich_help_panel=OUTPUT)
]


def _value(text: str) -> Any:
    """A ``--set`` value: TOML (``3``, ``0.5``, ``true``, ``[1, 2]``, ``"x"``), else the text."""
    import tomllib  # here, not at start-up: ``edlc --help`` loads only what its pages need

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise OptionError(f"--set value nested too deeply: {text[:40]}...") from None


def parse_sets(sets: list[str] | None) -> tuple[dict[str, Any], dict[str, str]]:
    """``--set KEY=VALUE`` words as ``(overrides, labels)``: dotted key -> value / the option.

    Raises:
        OptionError: A word without ``=`` or with an empty key.
    """
    overrides: dict[str, Any] = {}
    labels: dict[str, str] = {}
    for word in sets or ():
        key, sep, text = word.partition("=")
        key = key.strip()
        if not sep or not key:
            raise OptionError(f"--set {word}: expected KEY=VALUE, e.g. --set episodes=20")
        overrides[key] = _value(text.strip())
        labels[key] = f"--set {word}"
    return overrides, labels


def scenario_overrides(
    sets: list[str] | None = None, **named: Any
) -> tuple[dict[str, Any], dict[str, str]]:
    """The overrides of the shared options: ``(overrides, labels)``.

    Named ones first (``robots=...``; ``None``: not given), then every ``--set`` (which wins).
    """
    overrides: dict[str, Any] = {}
    labels: dict[str, str] = {}
    for key, value in named.items():
        if value is not None:
            overrides[key] = value
            labels[key] = f"--{key.replace('.', '-').replace('_', '-')} {value}"
    extra, extra_labels = parse_sets(sets)
    overrides.update(extra)
    labels.update(extra_labels)
    return overrides, labels


def load_cli_scenario(
    scenario: str,
    sets: list[str] | None = None,
    extra: Mapping[str, Any] | None = None,
    **named: Any,
) -> Any:
    """Load ``--scenario`` with the shared options applied (errors name the option).

    Args:
        scenario: A preset name or a TOML file.
        sets: The ``--set`` words.
        extra: More overrides given by a command's own options (e.g. ``physics.dt``).
        **named: ``robots``, ``nodes``, ``episodes``, ``ticks``, ``seed``, ...: ``None`` when not
            given.

    Raises:
        ScenarioError: The scenario or an override is invalid (naming the ``--set``).
    """
    from edlc.sim.scenario import load_scenario

    overrides, labels = scenario_overrides(sets, **{**dict(extra or {}), **named})
    return load_scenario(scenario, overrides, labels)
