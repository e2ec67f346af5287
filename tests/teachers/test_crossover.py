"""Crossover: with students.crossover a student chooses a teacher per decision group (move node).

So its active plan can navigate home with one teacher's table and to the victim sites with
another's, and the recorded plan messages name the node whose decisions each teacher sent.
"""

from __future__ import annotations

import numpy as np
import pytest
from school_helpers import GROUP_NODES

from edlc.experiment import RunConfig, run
from edlc.experiment.loop import Simulation
from edlc.record import read_run
from edlc.sim.scenario import load_scenario

TEACHERS = ("oracle", "dp")


def config(crossover: bool, seed: int = 3) -> RunConfig:
    sc = load_scenario("small", {"episodes": 4, "seed": seed, "students.crossover": crossover})
    return RunConfig(scenario=sc, teachers=TEACHERS, mix=True)


def play_watching(cfg: RunConfig):
    """Play without recording; after every home visit keep a copy of arrays.teacher."""
    sim = Simulation(cfg)
    school = sim.swarms[0].school
    seen: list[np.ndarray] = []
    visit = school.visit

    def watched(robots, samples, owner, arrays, graph):
        visit(robots, samples, owner, arrays, graph)
        seen.append(arrays.teacher.copy())

    school.visit = watched  # the real visit, observed
    sim.segments = False  # (a hook in every visit: the run plays tick by tick)
    sim.play(None, None)
    return sim, np.stack(seen)  # (visits, robots, groups)


def test_a_student_can_hold_decisions_from_two_teachers():
    _, held = play_watching(config(True))
    mixed = (held[..., 0] >= 0) & (held[..., 1] >= 0) & (held[..., 0] != held[..., 1])
    assert mixed.any()
    assert mixed.any(axis=0).sum() >= 2  # more than one student did it
    for a, b in ((0, 1), (1, 0)):  # both ways round
        assert ((held[..., 0] == a) & (held[..., 1] == b)).any()


def test_without_crossover_both_groups_always_follow_one_teacher():
    _, held = play_watching(config(False))
    assert (held[..., 0] == held[..., 1]).all()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("crossover") / "x.mcap"
    cfg = config(True)
    run(cfg, path)
    sim, _ = play_watching(cfg)  # the same run again (a run is a function of its config)
    rec = read_run(path, topics=["/messages", "/swarm/state"])
    return sim, rec.frame("/messages"), rec.frame("/swarm/state")


def test_plan_messages_name_the_node_each_teacher_sent(recorded):
    _, messages, _ = recorded
    plans = messages[messages["kind"] == "plan"]
    nodes = plans["node"].str.split(",")
    assert nodes.map(lambda ns: set(ns) <= set(GROUP_NODES) and len(ns) == len(set(ns))).all()
    single = plans[nodes.map(len) == 1]
    assert set(single["node"]) == set(GROUP_NODES)  # some plans carry one move node only
    senders = {n: set(single.loc[single["node"] == n, "sender"]) for n in GROUP_NODES}
    for n in GROUP_NODES:
        assert senders[n] == {f"teacher/{t}" for t in TEACHERS}
    requests = messages[messages["kind"] == "plan_request"]
    assert len(requests) == len(plans)
    assert (requests["node"].to_numpy() == plans["node"].to_numpy()).all()


def test_replaying_accepted_plan_messages_gives_the_teacher_of_every_decision(recorded):
    sim, messages, states = recorded
    n = sim.config.scenario.robots
    home = int(sim.world.graph.home)
    held = np.full((n, 2), -1)
    accepted = messages[(messages["kind"] == "plan") & messages["accepted"]]
    by_tick = dict(list(accepted.groupby("tick")))
    checked = 0
    for tick, state in states.groupby("tick"):
        for row in by_tick.get(tick, accepted.iloc[:0]).itertuples():
            r = int(row.receiver.removeprefix("robot/"))
            t = TEACHERS.index(row.sender.removeprefix("teacher/"))
            for node in row.node.split(","):
                held[r, GROUP_NODES.index(node)] = t
        robots = state["robot"].to_numpy()
        group = ((state["target"] >= 0) & (state["target"] != home)).to_numpy().astype(int)
        assert (state["teacher"].to_numpy() == held[robots, group]).all(), tick
        checked += 1
    assert checked == sim.config.scenario.total_ticks
    np.testing.assert_array_equal(held, sim.swarms[0].robots.arrays.teacher)
