"""The school's three parts (plan book, state, offers) and the names the rest of edlc uses.

``edlc.teachers.school`` keeps its public names; the school's arrays are those of its
:class:`SchoolState` under the school's own names (snapshots write them back by name); the plan
book answers what a slot says; a noisy channel's messages have the columns of a perfect one's.
"""

from __future__ import annotations

import numpy as np
from school_helpers import DECISIONS, arrive_home, make_swarm, tiny_graph, trip

from edlc.teachers import offers, plan_book, school, school_state
from edlc.teachers.channel import Channel
from edlc.teachers.messages import MessageKind
from edlc.teachers.oracle import OracleTeacher


def test_the_school_module_keeps_its_public_names() -> None:
    assert school.PlanBook is plan_book.PlanBook
    assert school.TRUST_RANGE is school_state.TRUST_RANGE
    assert school.BASELINE_RATE == school_state.BASELINE_RATE
    assert {"School", "PlanBook", "TRUST_RANGE", "MessageKind", "MessageLog"} <= set(school.__all__)
    assert offers.MIN_RATE > 0


def test_the_school_arrays_are_its_state_read_and_written_by_name() -> None:
    teachers = [OracleTeacher(tiny_graph(), decision_ids=DECISIONS, name=n) for n in "ab"]
    _, sch = make_swarm(teachers, 3)
    names = ("current", "source", "live_epsilon", "trust", "used", "baseline", "promised",
             "last_delivery", "offered", "accepted")  # fmt: skip
    for name in names:
        assert getattr(sch, name) is getattr(sch.state, name)
    assert sch._u is sch.state.u and sch._observed is sch.state.observed
    trust, draws = np.full((3, 2), 0.5), np.zeros_like(sch._u)
    sch.trust, sch._u, sch._observed = trust, draws, [(0, 1, 2.0, 3)]  # as a snapshot restores
    assert sch.state.trust is trust and sch.state.u is draws
    assert sch.mean_trust().tolist() == [0.5, 0.5]
    told: list = []
    sch.teachers[1].observe_delivery = lambda damage, ticks: told.append((damage, ticks))
    sch.begin_tick(1)  # draws into the restored array, tells the restored observation
    assert (draws != 0).any() and told == [(2.0, 3)] and sch._observed == []


def test_the_plan_book_says_what_a_slot_says() -> None:
    book = plan_book.PlanBook()
    plan = OracleTeacher(tiny_graph(), decision_ids=DECISIONS).plan()
    slot = book.add(plan)
    k, n = plan.next_hop.shape
    assert plan_book.group_rows(0, k).tolist() == [0]
    assert plan_book.group_rows(1, k).tolist() == list(range(1, k))
    plans, targets, nodes = np.array([slot, -1]), np.array([1, 1]), np.array([0, 0])
    assert book.next_hop(plans, targets, nodes).tolist() == [plan.next_hop[1, 0], -1]
    assert book.next_hop_one(slot, 1, 0) == plan.next_hop[1, 0]
    assert book.cost_to_target(plans, targets, nodes)[1] == np.inf
    assert book.cost_to_target_one(slot, 1, 0) == plan.cost_to_target[1, 0]
    held = book.held_rows([slot, -1], [0, 1], (k, n))
    assert held.shape == (k, n)
    assert (held[0] == plan.next_hop[0]).all() and (held[1:] == -1).all()


def test_a_noisy_channel_logs_the_columns_of_a_perfect_one() -> None:
    logs = []
    for channel in (Channel(), Channel(noise=0.5)):
        teachers = [OracleTeacher(tiny_graph(), decision_ids=DECISIONS, name=n) for n in "ab"]
        swarm, sch = make_swarm(teachers, 4, channel=channel)
        for robot in range(4):
            trip(swarm, robot, 40.0)
        arrive_home(swarm, sch, range(4), 1)
        logs.append(sch.messages)
    perfect, noisy = logs
    assert perfect.kind == noisy.kind and perfect.robot == noisy.robot  # the same draws
    plans = [i for i, k in enumerate(noisy.kind) if k == MessageKind.PLAN]
    assert plans and all(noisy.entries[i] == perfect.entries[i] for i in plans)
    assert any(noisy.corrupted[i] for i in plans) and not any(perfect.corrupted)
    for name, column in vars(noisy).items():  # the recorder sees the same kinds of values
        assert [type(v) for v in column] == [type(v) for v in getattr(perfect, name)], name
