"""Offline retraining from recorded runs (edlc.feedback.retrain, ``edlc retrain``).

* regression: a stored fixture run retrains to a stored model digest;
* fidelity: retraining the teacher a run started with reproduces what the teacher would have had
  at the start of the next episode (model and epsilon), also across episodes without samples;
* usefulness: retrained on runs recorded after a catastrophe, the new version knows the damaged
  world better and a swarm starts better with it than with its parent.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.experiment import RunConfig, run
from edlc.feedback.retrain import RetrainError, retrain
from edlc.lifecycle.registry import Registry
from edlc.record import read_run
from edlc.sim.scenario import load_scenario

FIXTURE = Path(__file__).resolve().parents[2] / "datasets" / "fixtures" / "retrain"


def test_fixture_run_retrains_to_the_stored_model_digest():
    expected = json.loads((FIXTURE / "expected.json").read_text())
    path = FIXTURE / expected["run"]
    assert path.stat().st_size < 300_000
    result = retrain([path], expected["teacher"])
    assert result.teacher.model.digest() == expected["model_digest"]
    assert result.teacher.model.n_edges == expected["edges"]
    assert result.teacher.epsilon == expected["epsilon"]
    assert result.samples == expected["samples"]
    assert result.episodes_folded == expected["episodes_folded"]
    assert result.runs[0].samples == expected["samples"]


def record(tmp_path: Path, name: str, teacher: str = "dp", **overrides) -> Path:
    sc = load_scenario("small", overrides)
    path = tmp_path / f"{name}.mcap"
    run(RunConfig(scenario=sc, teachers=(teacher,)), path)
    return path


def state_at_episode(path: Path, teacher: str, episode: int):
    """The last recorded /teachers/<t>/model message, and the epsilon at ``episode``."""
    rec = read_run(path, topics=[f"/teachers/{teacher}/model", "/episodes"])
    model = rec.messages(f"/teachers/{teacher}/model")[-1]
    ep = rec.frame("/episodes")
    row = ep[(ep["episode"] == episode) & (ep["teacher"] == teacher)]
    return model, float(row["epsilon"].iloc[0]), ep


@pytest.mark.parametrize(
    ("teacher", "overrides"),
    [
        ("dp", {"episodes": 4, "seed": 3}),
        ("dp-black", {"episodes": 6, "seed": 3, "robots": 1, "ticks": 10}),  # empty episodes
    ],
)
def test_retraining_the_starting_teacher_reproduces_the_next_model(tmp_path, teacher, overrides):
    """Retrain on a run of E episodes == the model the run with E + 1 episodes starts E + 1 with.

    The two runs are the same up to episode E (a run is a function of its config, and the number
    of episodes draws nothing), and a DP teacher folds episode E's samples at the start of E + 1.
    """
    e = overrides["episodes"]
    short = record(tmp_path, "short", teacher, **overrides)
    longer = record(tmp_path, "long", teacher, **{**overrides, "episodes": e + 1})
    result = retrain([short], teacher)
    model, epsilon, episodes = state_at_episode(longer, teacher, e + 1)
    new = result.teacher.model
    np.testing.assert_array_equal(np.asarray(model.edge_src), new.src)
    np.testing.assert_array_equal(np.asarray(model.edge_dst), new.indices)
    np.testing.assert_array_equal(np.asarray(model.edge_cost), new.cost)
    assert result.teacher.epsilon == epsilon
    assert result.episodes_folded == e
    if overrides.get("robots") == 1:  # the case this parameter is for
        assert (episodes["samples"].iloc[1:] == 0).any()


def test_retrain_refuses_teachers_that_do_not_learn_and_unknown_names(tmp_path):
    path = record(tmp_path, "oracle", "oracle", episodes=1, seed=1)
    with pytest.raises(RetrainError, match="does not learn"):
        retrain([path], "oracle")
    with pytest.raises(RetrainError, match="no teacher named 'dp'"):
        retrain([path], "dp")
    with pytest.raises(RetrainError, match="no runs"):
        retrain([], "dp")


CATASTROPHE = {"p_delete": 0.5, "p_add": 0.1, "cost_noise": 0.5}
WORLD = 2


@pytest.fixture(scope="module")
def after_catastrophe(tmp_path_factory):
    """A run whose world is damaged after episode 3, retrained; parent and child registered."""
    tmp = tmp_path_factory.mktemp("catastrophe")
    path = record(
        tmp,
        "damaged",
        world_seed=WORLD,
        seed=WORLD,
        episodes=8,
        damage=[{"after_episode": 3, **CATASTROPHE}],
    )
    result = retrain([path], "dp")
    reg = Registry(tmp / "registry")
    parent = reg.register("dp", result.parent, trainer={"method": "initial"})
    child = reg.register(
        "dp",
        result.teacher,
        parent=parent.version,
        trainer={"method": "retrain"},
        metrics=result.evaluation,
    )
    return tmp, path, result, reg, parent, child


def test_retrained_map_matches_the_damaged_world_better(after_catastrophe):
    _, _, result, _, _, _ = after_catastrophe
    ev = result.evaluation
    assert ev["wrong_edges_after"] < ev["wrong_edges_before"]
    assert ev["prediction_error_after"] <= ev["prediction_error_before"]
    assert result.changes["edges_removed"] > 0  # it learned about destroyed edges


def test_a_swarm_starts_better_with_the_retrained_version(after_catastrophe):
    tmp, damaged, _, reg, parent, child = after_catastrophe
    assert reg.lineage("dp", child.version)[0].version == parent.version
    sc = load_scenario(
        "small",
        {
            "world_seed": WORLD,
            "seed": 100,
            "episodes": 2,
            "damage": [{"after_episode": 0, **CATASTROPHE}],
        },
    )
    early = {}
    for info in (parent, child):
        out = tmp / f"start-{info.version}.mcap"
        result = run(RunConfig(scenario=sc, teachers=(info.spec,)), out, registry=reg)
        early[info.version] = float(np.mean(result.rewards("dp")))
    # the same damaged world as the training run (same world seed, same damage draw)
    trained_on = read_run(damaged, topics=["/world/graph"]).messages("/world/graph")[-1]
    started_in = read_run(out, topics=["/world/graph"]).messages("/world/graph")[-1]
    for field in ("edge_src", "edge_dst", "edge_cost"):
        assert list(getattr(trained_on, field)) == list(getattr(started_in, field))
    assert early[child.version] > early[parent.version]


def test_cli_retrain_registers_the_retrained_model(tmp_path):
    path = FIXTURE / "run.mcap"
    reg = tmp_path / "registry"
    res = CliRunner().invoke(
        app, ["retrain", str(path), "--teacher", "dp", "--registry", str(reg), "--json"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.output, parse_constant=pytest.fail)  # strict JSON: no Infinity
    assert out["version"] == "dp@1" and out["parent"] is None
    teacher, info = Registry(reg).load("dp@1")
    expected = json.loads((FIXTURE / "expected.json").read_text())
    assert teacher.model.digest() == expected["model_digest"]
    assert info.runs[0].sha256 == out_sha(path)
    samples = read_run(path, topics=["/samples"]).frame("/samples")
    last_tick = read_run(path, topics=["/episodes"]).frame("/episodes")["tick"].max()
    first, last = info.runs[0].tick_range  # inclusive, as the registry documents it
    assert (first, last) == (samples["sample_tick"].min(), samples["tick"].max())
    assert last <= last_tick
    res = CliRunner().invoke(
        app, ["retrain", str(path), "-t", "dp", "--from", "1", "--registry", str(reg), "--json"]
    )
    assert res.exit_code == 0, res.output
    second = json.loads(res.output)
    assert second["version"] == "dp@2" and second["parent"] == "dp@1"
    assert Registry(reg).get("dp", 2).parent == 1


def out_sha(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()
