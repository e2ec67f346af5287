"""Scenarios: the parameters of a run, the presets, loading, and their canonical TOML.

The parameters are :mod:`~edlc.sim.scenario.model`, the presets
:mod:`~edlc.sim.scenario.presets`, loading :mod:`~edlc.sim.scenario.load` and the canonical TOML
recorded into every run :mod:`~edlc.sim.scenario.canonical`.

``from edlc.sim.scenario import load_scenario, Scenario`` is the usual entry point.
"""

from edlc.sim.scenario.load import load_scenario
from edlc.sim.scenario.model import (
    ChannelParams,
    DamageEvent,
    GraphParams,
    Scenario,
    ScenarioError,
    StudentParams,
    TeacherMapParams,
    VictimParams,
)
from edlc.sim.scenario.presets import PRESETS, preset, preset_names

__all__ = [
    "PRESETS",
    "ChannelParams",
    "DamageEvent",
    "GraphParams",
    "Scenario",
    "ScenarioError",
    "StudentParams",
    "TeacherMapParams",
    "VictimParams",
    "load_scenario",
    "preset",
    "preset_names",
]
