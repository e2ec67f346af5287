"""Compiled segments (many ticks a call) against the tick-by-tick loop: the same run, bit for bit.

An unrecorded graph-world run on the compiled engine plays its ticks in segments
(:mod:`edlc.experiment.segments`). Here the same configs are played both ways and compared on
everything the run keeps: the episode results and a full snapshot of the simulation afterwards
(the robots' arrays and sample buffers, the school's state and plan book, every teacher's model,
pending samples, earnings and epsilon, and every random generator's state).
"""

from __future__ import annotations

from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from edlc.experiment import RunConfig, run, segments
from edlc.experiment.loop import Simulation
from edlc.experiment.segments import why_not_segments
from edlc.experiment.snapshot import capture_npz
from edlc.sim.scenario import load_scenario


def _played(config: RunConfig, segments: bool) -> Simulation:
    sim = Simulation(config)
    sim.segments = segments
    sim.play(None, None)
    return sim


def assert_same_run(config: RunConfig) -> Simulation:
    """Play ``config`` tick by tick and in segments; assert the same results and state."""
    by_tick, in_segments = _played(config, False), _played(config, True)
    assert in_segments._segment_parts, why_not_segments(in_segments.swarms)
    assert by_tick._segment_parts is None
    assert in_segments.episodes == by_tick.episodes
    assert in_segments.tick == by_tick.tick
    assert capture_npz(in_segments, 0, []) == capture_npz(by_tick, 0, [])
    return in_segments


def small(episodes: int = 3, **overrides: Any) -> Any:
    return load_scenario("small", {"episodes": episodes, **overrides})


@pytest.mark.parametrize(
    ("teachers", "mix"),
    [(("dp",), False), (("dp-black",), False), (("oracle", "dp-red"), True),
     (("oracle", "dp", "dp-black"), True), (("braggart", "dp"), True), (("oracle", "dp"), False)],
)  # fmt: skip
def test_segments_play_the_run_of_the_tick_loop(teachers: tuple[str, ...], mix: bool) -> None:
    assert_same_run(RunConfig(scenario=small(), teachers=teachers, mix=mix, engine="compiled"))


def test_segments_under_damage_and_with_crossover_and_report_all() -> None:
    scenario = small(
        episodes=5,
        robots=10,
        nodes=36,
        seed=12,
        damage=[
            {"after_episode": 2, "p_delete": 0.4, "p_add": 0.1, "cost_noise": 0.5},
            {"after_episode": 3, "p_delete": 0.2, "p_add": 0.1, "cost_noise": 0.3},
        ],
        **{"students.crossover": True, "students.report_all": True},
    )
    assert_same_run(
        RunConfig(scenario=scenario, teachers=("oracle", "dp-black"), mix=True, engine="compiled")
    )


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    robots=st.integers(1, 12),
    ticks=st.integers(1, 40),
    teachers=st.sampled_from(
        [("dp",), ("dp-black",), ("oracle", "dp-black"), ("braggart", "dp-red", "dp")]
    ),
    crossover=st.booleans(),
    report_all=st.booleans(),
    explore=st.booleans(),
    fallback=st.sampled_from(["random", "first"]),
    loop_guard=st.booleans(),
)
def test_random_runs_are_the_same_in_segments(
    seed: int, robots: int, ticks: int, teachers: tuple[str, ...], crossover: bool,
    report_all: bool, explore: bool, fallback: str, loop_guard: bool,
) -> None:  # fmt: skip
    scenario = small(
        episodes=2, seed=seed, robots=robots, ticks=ticks,
        **{"students.crossover": crossover, "students.report_all": report_all,
           "students.explore": explore, "students.fallback": fallback,
           "students.loop_guard": loop_guard},
    )  # fmt: skip
    assert_same_run(
        RunConfig(scenario=scenario, teachers=teachers, mix=len(teachers) > 1, engine="compiled")
    )


def test_the_sample_buffer_and_the_hand_in_log_grow_mid_segment(monkeypatch: Any) -> None:
    """Robots that stay away from home long fill their buffers: the call returns, grows, goes on."""
    from edlc.sim.rescue import arrays

    monkeypatch.setattr(arrays, "INITIAL_CAPACITY", 64)
    scenario = small(episodes=2, ticks=300, **{"victims.locate_p": 0.0})
    sim = assert_same_run(RunConfig(scenario=scenario, teachers=("dp",), engine="compiled"))
    assert sim.swarms[0].robots.samples.capacity > 64  # (it grew)


@pytest.mark.parametrize(
    ("config", "why"),
    [
        (RunConfig(scenario=small(), teachers=("dp",), engine="batched"), "compiled graph"),
        (
            RunConfig(
                scenario=small(**{"channel.noise": 0.1}), teachers=("dp",), engine="compiled"
            ),
            "channel",
        ),
        (
            RunConfig(scenario=small(), teachers=("dp",), trace_xbt=True, engine="batched"),
            "compiled graph",
        ),
    ],
)
def test_runs_the_segments_cannot_play_go_tick_by_tick(config: RunConfig, why: str) -> None:
    sim = Simulation(config)
    reason = why_not_segments(sim.swarms)
    assert reason is not None and why in reason
    sim.play(None, None)
    assert not sim._segment_parts


def _recording(config: RunConfig, path: Any, segments: bool, monkeypatch: Any) -> bytes:
    monkeypatch.setattr(Simulation, "segments", segments)
    run(config, path)
    return path.read_bytes()


@pytest.mark.parametrize(
    ("teachers", "mix", "overrides"),
    [
        (("dp",), False, {}),
        (("oracle", "dp-black", "braggart"), True, {"students.crossover": True}),
        (("oracle", "dp"), False, {"students.report_all": True}),  # two swarms, in step
        (
            ("oracle", "dp-black"),
            True,
            {"damage": [{"after_episode": 1, "p_delete": 0.4, "p_add": 0.1, "cost_noise": 0.3}]},
        ),
    ],
)
def test_a_recorded_run_in_segments_has_the_bytes_of_the_tick_loop(
    teachers: tuple[str, ...], mix: bool, overrides: dict, tmp_path: Any, monkeypatch: Any
) -> None:
    config = RunConfig(
        scenario=small(episodes=3, **overrides), teachers=teachers, mix=mix, engine="compiled"
    )
    by_tick = _recording(config, tmp_path / "tick.mcap", False, monkeypatch)
    in_segments = _recording(config, tmp_path / "segments.mcap", True, monkeypatch)
    assert in_segments == by_tick


def test_a_recorded_window_holds_the_largest_tick(tmp_path: Any, monkeypatch: Any) -> None:
    """Windows of a few ticks (a tiny RECORD_ROWS) give the same file as windows of 64."""
    config = RunConfig(scenario=small(episodes=2), teachers=("oracle", "dp"), mix=True,
                       engine="compiled")  # fmt: skip
    wide = _recording(config, tmp_path / "wide.mcap", True, monkeypatch)
    monkeypatch.setattr(segments, "RECORD_ROWS", 1)
    narrow = _recording(config, tmp_path / "narrow.mcap", True, monkeypatch)
    assert narrow == wide


def _recorded_both_ways(config: RunConfig, tmp_path: Any, monkeypatch: Any) -> Any:
    """Record ``config`` tick by tick and in segments; assert the same file; read it."""
    from edlc.record import read_run

    by_tick = _recording(config, tmp_path / "tick.mcap", False, monkeypatch)
    in_segments = _recording(config, tmp_path / "segments.mcap", True, monkeypatch)
    assert in_segments == by_tick
    return read_run(tmp_path / "segments.mcap")


def test_poses_every_k_ticks_in_segments_and_tick_by_tick(tmp_path: Any, monkeypatch: Any) -> None:
    """``recording.poses_every``: poses at the multiples of K, the same file both ways."""
    config = RunConfig(
        scenario=small(episodes=2, **{"recording.poses_every": 7}),
        teachers=("oracle", "dp-black"),
        mix=True,
        engine="compiled",
    )
    run_ = _recorded_both_ways(config, tmp_path, monkeypatch)
    ticks = sorted(set(run_.frame("/swarm/poses")["tick"].tolist()))
    assert ticks == list(range(0, 2 * config.scenario.ticks, 7))
    assert run_.topics["/swarm/state"].count == 2 * config.scenario.ticks


def test_state_every_k_ticks_in_segments_and_tick_by_tick(tmp_path: Any, monkeypatch: Any) -> None:
    """``recording.state_every``: the state at the multiples of K, the same file both ways, and
    ``replay --verify`` re-creates it (the option is in the recorded scenario)."""
    from edlc.experiment.verify import verify_run

    config = RunConfig(
        scenario=small(episodes=2, **{"recording.state_every": 5, "recording.poses_every": 10}),
        teachers=("oracle", "dp"),
        mix=True,
        engine="compiled",
    )
    run_ = _recorded_both_ways(config, tmp_path, monkeypatch)
    state = run_.frame("/swarm/state")
    assert sorted(set(state["tick"].tolist())) == list(range(0, 2 * config.scenario.ticks, 5))
    assert run_.config["scenario"]["recording"]["state_every"] == 5
    result = verify_run(tmp_path / "segments.mcap")
    assert result.ok, result.describe()
