"""Scenarios: the parameters of a run (:mod:`.model`), the presets (:mod:`.presets`), loading
(:mod:`.load`) and the canonical TOML recorded into every run (:mod:`.canonical`).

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
