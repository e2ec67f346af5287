"""Whole runs in the physics world: determinism, bounds, engines, damage, and the CLI options."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.experiment import RunConfig, run
from edlc.experiment.loop import Simulation
from edlc.record import read_run
from edlc.sim.scenario import load_scenario

SMALL = {"world": "physics", "episodes": 2, "ticks": 30, "robots": 6, "physics.substeps": 20}


def test_same_seed_same_bytes_and_real_motion_inside_the_walls(tmp_path: Path):
    sc = load_scenario("small", SMALL)
    config = RunConfig(scenario=sc, teachers=("dp",))
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    run(config, a)
    run(config, b)
    assert a.read_bytes() == b.read_bytes()
    rec = read_run(a)
    state = rec.frame("/swarm/state")
    poses = rec.frame("/swarm/poses")
    assert len(state) == len(poses) == sc.total_ticks * sc.robots
    graph = sc.generate_graph(np.random.default_rng(np.random.SeedSequence(sc.seed).spawn(8)[0]))
    lo, hi = -10.0, sc.size + 10.0  # the walls: corridor_width beyond the graph's box
    assert lo <= graph.coords.min() and graph.coords.max() <= hi - 10
    for frame in (state, poses):
        assert frame["x"].between(lo, hi).all() and frame["y"].between(lo, hi).all()
    assert np.isfinite(state["heading"]).all()
    # continuous motion: mostly off the nodes, and every robot moves from tick to tick
    xy = state[["x", "y"]].to_numpy()
    off_node = np.hypot(*(xy - graph.coords[state["node"].to_numpy()]).T) > 6
    assert off_node.mean() > 0.5
    step = state.groupby("robot")[["x", "y"]].diff().abs().sum(axis=1)
    assert (step > 1).mean() > 0.5


def test_a_different_seed_gives_a_different_run(tmp_path: Path):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    run(RunConfig(scenario=load_scenario("small", SMALL), teachers=("dp",)), a)
    run(RunConfig(scenario=load_scenario("small", {**SMALL, "seed": 1}), teachers=("dp",)), b)
    assert a.read_bytes() != b.read_bytes()


def _play(engine: str, **over):
    sc = load_scenario("small", {**SMALL, **over})
    sim = Simulation(RunConfig(scenario=sc, teachers=("dp",), engine=engine))
    sim.play(None, None)
    return sim


@pytest.mark.parametrize("other", ["reference", "compiled"])
def test_the_engines_agree(other: str):
    a, b = _play("batched", robots=5), _play(other, robots=5)
    assert a.swarms[0].ticker.mode == "batched" and b.swarms[0].ticker.mode == other
    assert [e.reward for e in a.episodes] == [e.reward for e in b.episodes]
    wa, wb = a.worlds[0], b.worlds[0]
    assert np.array_equal(wa.pos, wb.pos) and (wa.moves, wa.failures) == (wb.moves, wb.failures)
    assert np.array_equal(a.swarms[0].robots.arrays.node, b.swarms[0].robots.arrays.node)


def test_damage_never_lets_a_robot_cross_a_missing_edge():
    sc = load_scenario(
        "small",
        {
            **SMALL,
            "episodes": 4,
            "ticks": 25,
            "robots": 8,
            "damage": [{"every": 1, "p_delete": 0.4, "p_add": 0.1, "reconnect": True}],
        },
    )
    sim = Simulation(RunConfig(scenario=sc, teachers=("oracle",)))
    world = sim.worlds[0]
    swarm = sim.swarms[0].robots
    last = swarm.arrays.node.copy()
    crossed: list[bool] = []
    after = world.after_tick

    def check(robots):
        nonlocal last
        after(robots)
        node = robots.arrays.node
        moved = node != last
        crossed.extend(world.graph.has_edge(last[moved], node[moved]).tolist())
        last = node.copy()

    world.after_tick = check
    graphs = []
    changed = world.graph_changed

    def on_damage():
        graphs.append(world.graph)
        changed()

    world.graph_changed = on_damage
    sim.play(None, None)
    assert len(graphs) == 3 and len(crossed) > 20
    assert all(crossed)  # every arrival was along an edge of the graph of its time
    assert world.failures > 0  # the stale oracle planned destroyed edges: reported failures


def test_physics_needs_a_valid_physics_table():
    from edlc.sim.scenario import ScenarioError

    with pytest.raises(ScenarioError, match=r"^override: physics.speed: must be > 0$"):
        load_scenario("small", {"world": "physics", "physics.speed": 0})  # refused as it loads


# ------------------------------------------------------------------------------ CLI
runner = CliRunner()


def test_cli_physics_options_reach_the_recorded_scenario(tmp_path: Path):
    out = tmp_path / "p.mcap"
    result = runner.invoke(
        app,
        [
            "simulate",
            "-s",
            "small",
            "--world",
            "physics",
            "--episodes",
            "1",
            "--ticks",
            "8",
            "--robots",
            "3",
            "--speed",
            "80",
            "--substeps",
            "12",
            "--physics-dt",
            "0.02",
            "--robot-radius",
            "2",
            "-t",
            "oracle",
            "-o",
            str(out),
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["ticks"] == 8
    scenario = read_run(out).config["scenario"]
    assert scenario["world"] == "physics"
    assert scenario["physics"] == {"speed": 80.0, "substeps": 12, "dt": 0.02, "robot_radius": 2.0}


@pytest.mark.parametrize(
    ("args", "code", "text"),
    [
        (["--world", "moon"], 2, "'moon' is not one of"),
        (["--world", "physics", "--speed", "-1"], 1, "physics.speed: must be > 0"),
    ],
)
def test_cli_physics_errors(tmp_path: Path, args: list[str], code: int, text: str):
    result = runner.invoke(
        app,
        ["simulate", "-s", "small", "--episodes", "1", "-q", "-o", str(tmp_path / "x.mcap"), *args],
    )
    assert result.exit_code == code
    assert text in result.output
    assert not (tmp_path / "x.mcap").exists()
