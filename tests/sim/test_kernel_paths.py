"""The kernels' rare paths, each against the engine (or library) the kernel must equal.

The engine tests drive the compiled kernels through whole runs; the paths here are the ones those
runs (almost) never reach, checked on tiny worlds tick by tick against the batched and reference
engines, so they also run quickly as plain Python (``EDLC_NO_JIT=1``, the coverage run of
``scripts/kernel-coverage``):

* robots that never visited home, so have no plan and no teacher (no planned hop, the epsilon of
  "no teacher"), with and without exploration (``explore=False``);
* a RUNNING return drive whose robot no longer carries anything (``when carrying`` fails when the
  branch resumes: the choice goes on with the explore branch);
* the shortest-path kernel as Python: scipy's results, ties included, on threads and from its cache;
  the reversed CSR and the targets' round-trip hops against numpy.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rescue_rig import Q_DESIGN, Rig, make_teacher, worlds
from test_physics_engines import CROWDED, ENGINES, PhysicsRig, small_graph
from test_physics_engines import assert_same as assert_same_physics
from test_rescue_engines import assert_same, snapshot
from test_rescue_q_engines import assert_same_q
from test_shortest import assert_plan_helpers_exact, assert_same_as_scipy, tied_graphs

from edlc.codes import Activity
from edlc.sim import shortest
from edlc.sim.generate import generate_graph, teacher_map
from edlc.xbt.nodes import Status

_RUN = int(Status.RUNNING)
_RETURN, _EXPLORE = int(Activity.RETURN), int(Activity.EXPLORE)


# ------------------------------------------------------------------ robots without a plan
def _play_unplanned(rigs: list[Rig], away: np.ndarray, episodes: int, ticks: int, q: bool) -> int:
    """Tick the rigs side by side, the robots ``away`` put on node 1 before they saw home."""
    b, *others = rigs
    unplanned = 0
    for e in range(episodes):
        for rig in rigs:
            rig.begin_episode()
            if e == 0:
                rig.place(1, robots=away)
        for t in range(ticks):
            unplanned += int((b.arrays.plan < 0).all(axis=1).sum())
            sb = snapshot(b, b.step())
            for r in others:
                where = f"{r.ticker.mode}: ep {e + 1} tick {t}"
                assert_same(sb, snapshot(r, r.step()), where)
                if q:
                    assert_same_q(b, r, where)
    return unplanned


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    world=worlds(),
    eps=st.sampled_from([0.0, 1.0]),
    seed=st.integers(0, 2**16),
    n=st.integers(2, 5),
    explore=st.booleans(),
    q=st.booleans(),
)
def test_robots_without_a_plan_move_alike_in_every_engine(world, eps, seed, n, explore, q) -> None:
    # A robot that has not been home has no plan (plan -1) and no teacher: no planned hop, the
    # true out-edges in table order, the exploration rate of "no teacher" (explore=False: none),
    # the potential 0 of go_learn, no plan hop for the Q columns.
    real, believed = world
    rigs = [
        Rig(
            engine,
            n,
            graph=real,
            teacher=make_teacher("dp", believed, eps),
            seed=seed,
            design=Q_DESIGN if q else None,
            explore=explore,
        )
        for engine in ("batched", "reference", "compiled")
    ]
    away = np.arange(0, n, 2)
    assert _play_unplanned(rigs, away, episodes=2, ticks=8, q=q) > 0


# ------------------------------------------------------------------ physics: a halted return drive
def test_a_running_return_drive_without_a_victim_fails_on_to_explore() -> None:
    # The root choice resumes a RUNNING branch at its move, but a `when` re-checks its condition:
    # a robot driving home that no longer carries anything (no rule of the run does that: the
    # state is edited here) fails `when carrying`, and the choice goes on with the explore branch
    # in the same tick.
    real, believed = small_graph(3)
    physics = {**CROWDED, "timeout_ticks": 50}  # long drives: they stay RUNNING
    rigs = []
    for engine in ENGINES:
        teacher = make_teacher("dp", believed, 0.2)
        rigs.append(PhysicsRig(engine, 10, real, teacher, 5, physics=physics))
    for rig in rigs:
        rig.school.begin_episode(1, rig.swarm)
    halted = 0
    for t in range(80):
        first, *others = (rig.step() for rig in rigs)
        for rig, seen in zip(rigs[1:], others, strict=True):
            assert_same_physics(first, seen, f"{rig.ticker.mode}: tick {t}")
        a = rigs[0].swarm.arrays
        driving_home = np.flatnonzero(
            (first["status"] == _RUN) & a.carrying & (a.activity == _RETURN)
        )
        if driving_home.size == 0 or halted:
            continue
        robot = int(driving_home[0])
        for rig in rigs:
            rig.swarm.arrays.carrying[robot] = False
        first, *others = (rig.step() for rig in rigs)
        for rig, seen in zip(rigs[1:], others, strict=True):
            assert_same_physics(first, seen, f"{rig.ticker.mode}: the halted tick")
        assert first["arrays.activity"][robot] == _EXPLORE  # target_victim ticked this tick
        assert first["arrays.target"][robot] > 0
        halted += 1
    assert halted == 1


# ------------------------------------------------------------------ shortest paths as Python
@settings(max_examples=60, deadline=None)
@given(tied_graphs())
def test_the_dijkstra_kernel_as_written_gives_scipys_results(graph) -> None:
    # Under EDLC_NO_JIT=1 reverse_dijkstra calls scipy; the kernel's code is checked as Python
    # by taking the kernel's path anyway (compiled, the same check as test_shortest.py).
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(shortest, "JIT", True)
        assert_same_as_scipy(graph, np.arange(graph.n_nodes))


@settings(max_examples=60, deadline=None)
@given(tied_graphs(), st.randoms(use_true_random=False))
def test_the_plan_helpers_as_written_equal_numpy(graph, rnd) -> None:
    targets = np.array([rnd.randrange(graph.n_nodes) for _ in range(rnd.randint(1, 5))])
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(shortest, "JIT", True)
        assert_plan_helpers_exact(graph, targets)


def test_the_dijkstra_kernel_splits_rows_over_threads_and_serves_its_last_result() -> None:
    rng = np.random.default_rng(2)
    world = generate_graph(60, rng)
    model = teacher_map(world, rng)
    targets = np.arange(0, 60, 1)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(shortest, "JIT", True)
        mp.setattr(shortest, "_last", None)
        mp.setattr(shortest.os, "cpu_count", lambda: 2)
        assert len(shortest._row_chunks(targets.size)) == 2
        assert_same_as_scipy(model, targets)  # two threads of 30 rows
        kept = shortest._last
        assert kept is not None and kept[0] is model
        dist, pred = shortest.reverse_dijkstra(model, targets, use_kernel=True)
        assert shortest._last is kept  # served from the last result...
        assert dist is not kept[2] and pred is not kept[3]  # ... as copies
        dist[:] = -1.0
        again, _ = shortest.reverse_dijkstra(model, targets, use_kernel=True)
        assert np.array_equal(again, kept[2]) and (again >= 0).all()
        want, _ = shortest.reverse_dijkstra(model, targets, use_kernel=False)
        assert np.array_equal(again, want)
