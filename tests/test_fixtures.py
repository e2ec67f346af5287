"""Regression tests from the stored fixture runs in datasets/fixtures/.

Each fixture is re-simulated from the configuration stored in its own file and must match it
message for message; a behaviour change fails with the fixture, topic, field, robot and tick.
Regenerate on purpose with `edlc fixtures update` (and review what it says changed).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from edlc.record import read_run
from edlc.record.info import run_summary
from edlc.testing.fixtures import check_fixture, load_specs, stable_summary

FIXTURES_DIR = Path(__file__).resolve().parent.parent / "datasets" / "fixtures"
SPECS = load_specs(FIXTURES_DIR)


@pytest.mark.parametrize("spec", SPECS, ids=[s.name for s in SPECS])
def test_fixture_resimulates_identically(spec):
    problem = check_fixture(spec, FIXTURES_DIR)
    assert problem is None, problem


@pytest.mark.parametrize("spec", SPECS, ids=[s.name for s in SPECS])
def test_fixture_summary_matches_stored_info(spec):
    path = FIXTURES_DIR / f"{spec.name}.mcap"
    stored = json.loads(path.with_suffix(".info.json").read_text())
    assert stable_summary(run_summary(path)) == stored


@pytest.mark.parametrize("spec", SPECS, ids=[s.name for s in SPECS])
def test_fixture_is_small_and_complete(spec):
    path = FIXTURES_DIR / f"{spec.name}.mcap"
    assert path.stat().st_size < 1024 * 1024
    run = read_run(path, topics=["/episodes"])
    assert run.complete
    assert run.episodes == spec.config().scenario.episodes


def test_changed_world_rule_names_fixture_topic_and_tick(monkeypatch):
    """A changed rule (the pick-up reward) is caught, and the message says where."""
    import edlc.sim.rescue as rescue

    original = rescue.RescueSwarm.__init__

    def patched(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.pickup_reward = 11.0

    monkeypatch.setattr(rescue.RescueSwarm, "__init__", patched)
    spec = next(s for s in SPECS if s.name == "static")
    problem = check_fixture(spec, FIXTURES_DIR)
    assert problem is not None
    assert problem.startswith("fixture static: tick ")
    assert "/swarm/state" in problem or "/rewards" in problem
