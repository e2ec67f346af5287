"""The shipped test kit works on users' leaves and runs, and its checks can fail."""

from __future__ import annotations

import pytest

import edlc.testing as kit
from edlc.testing.scripted import ScriptWorld, leaf_roles, registry_for
from edlc.xbt.leaves import LeafRegistry
from edlc.xbt.nodes import Action, Choice, Condition, Sequence

TREE = Choice((Sequence((Condition("ready"), Action("work"))), Action("rest")))


def scripted(n: int, seed: int = 0) -> tuple[ScriptWorld, LeafRegistry]:
    roles = leaf_roles(TREE)
    return ScriptWorld.random(roles, n, seed), registry_for(roles)


def test_check_world_passes_on_leaves_whose_two_forms_agree():
    world, registry = scripted(6)
    assert kit.check_world(world, registry, TREE, ticks=15) == 90
    assert world.calls["ready"].sum() == 0  # the caller's world is not ticked


def test_check_world_names_the_tick_and_agent_where_the_forms_disagree():
    world, registry = scripted(4)
    honest = registry.get("action", "work")
    bad = LeafRegistry()
    for spec in registry.specs():
        if spec.name != "work":
            bad.add(spec.kind, spec.name, spec.fn, batched=spec.batched)

    def off_by_a_bit(w, agents):
        status, reward = honest.batched(w, agents)
        return status, reward + (agents == 2) * 1e-12

    bad.add("action", "work", honest.fn, batched=off_by_a_bit)
    with pytest.raises(kit.CheckError, match=r"tick \d+, agent 2: reference gives"):
        kit.check_world(world, bad, TREE, ticks=30)


def test_check_world_with_a_reference_only_leaf_compares_the_fallback():
    world, registry = scripted(2)
    only_ref = LeafRegistry()
    for spec in registry.specs():
        only_ref.add(
            spec.kind, spec.name, spec.fn, batched=None if spec.name == "rest" else spec.batched
        )
    # the batched evaluator falls back to the reference form per agent: they still agree
    assert kit.check_world(world, only_ref, TREE, ticks=5) == 10


def test_check_determinism_on_the_small_scenario():
    report = kit.check_determinism(
        "small", overrides={"robots": 3, "nodes": 20, "episodes": 2, "ticks": 15, "seed": 4}
    )
    assert len(report.sha256) == 64 and report.size > 1000
    assert report.runs == ("run 1", "run 2")


def test_check_determinism_fails_on_a_run_that_reads_the_clock(monkeypatch):
    import time

    from edlc.experiment.loop import Simulation
    from edlc.sim.rescue import leaves

    original = leaves.RescueSwarm.begin_tick

    def leaky(self, tick):
        original(self, tick)
        self.arrays.reward[:1] += time.perf_counter_ns() % 7  # a hidden input

    monkeypatch.setattr(leaves.RescueSwarm, "begin_tick", leaky)
    monkeypatch.setattr(Simulation, "segments", False)  # (compiled segments call no begin_tick)
    with pytest.raises(kit.CheckError, match="not deterministic"):
        kit.check_determinism(
            "small",
            overrides={"robots": 3, "nodes": 20, "episodes": 1, "ticks": 30, "seed": 4},
            repeats=3,
        )


def test_fixture_helpers_take_their_folder(tmp_path, monkeypatch):
    (tmp_path / "fixtures.toml").write_text(
        '[tiny]\nscenario = "small"\nteachers = ["dp"]\n'
        "overrides = { robots = 3, nodes = 20, episodes = 2, ticks = 15, seed = 2 }\n"
    )
    spec = kit.load_specs(tmp_path)[0]
    assert "is missing" in kit.check_fixture(spec, tmp_path)
    assert kit.update_fixtures(tmp_path) and (tmp_path / "tiny.mcap").exists()
    assert kit.check_fixture(spec, tmp_path) is None

    from edlc.sim.rescue import leaves

    original = leaves.RescueSwarm.__init__

    def changed_rule(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.pickup_reward = 11.0

    monkeypatch.setattr(leaves.RescueSwarm, "__init__", changed_rule)
    assert kit.check_fixture(spec, tmp_path).startswith("fixture tiny: tick ")
