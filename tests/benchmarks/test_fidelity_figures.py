"""The figures of ``benchmarks/fidelity.py``: floor, plateau, recovery, the original's output."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "fidelity.py"
_spec = importlib.util.spec_from_file_location("fidelity", _PATH)
assert _spec is not None and _spec.loader is not None
fidelity = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fidelity)


def test_floor_episode_is_where_epsilon_stays_at_the_floor() -> None:
    eps = [1.0, 0.8, 0.28, 0.09, 0.0265, 0.006, 0.01, 0.01]
    assert fidelity.figures([0.0] * 8, eps, [])["floor_episode"] == 6
    # Back at the cap after touching the floor: the floor is not where it stays.
    eps = [1.0, 0.8, 0.01, 0.8, 0.01, 0.01]
    assert fidelity.figures([0.0] * 6, eps, [])["floor_episode"] == 5
    assert fidelity.figures([0.0] * 3, [0.8, 0.3, 0.8], [])["floor_episode"] is None
    assert fidelity.figures([0.0] * 3, [0.0, 0.0, 0.0], [])["floor_episode"] is None  # an oracle


def test_recovery_counts_episodes_back_to_80_percent_of_the_level_before_the_damage() -> None:
    rewards = [10.0] * 10 + [-1.0, 2.0, 8.5, 9.0] + [10.0] * 26
    fig = fidelity.figures(rewards, [0.01] * 40, [10])
    assert fig["recovery"] == {"10": 3}  # episode 13 (8.5 >= 8.0) is the first back
    stuck = [10.0] * 10 + [-1.0] * 30
    assert fidelity.figures(stuck, [0.8] * 40, [10])["recovery"] == {"10": None}
    never_good = [-1.0] * 40
    assert fidelity.figures(never_good, [0.8] * 40, [10])["recovery"] == {"10": None}


def test_a_good_episode_before_a_collapse_is_not_a_recovery() -> None:
    # the trap of issue 25: the episode after the damage still runs on the old plan, then the
    # run falls to -1 and is back only after 7 episodes, just before the next damage
    rewards = [8.0] * 10 + [7.0] + [-1.0] * 7 + [8.0] * 2 + [7.0, -1.0] + [8.0] * 8
    fig = fidelity.figures(rewards, [0.8] * 30, [10, 20])
    assert fig["recovery"] == {"10": 9, "20": 3}


def test_plateau_episode_and_mean() -> None:
    rewards = [-3.0] * 13 + [9.6] + [10.0] * 86
    fig = fidelity.figures([x * 1e6 for x in rewards], [0.01] * 100, [])
    assert fig["plateau_episode"] == 14
    assert fig["mean_31_100"] == pytest.approx(10.0)


def test_parse_original_shifts_the_printed_epsilon_to_the_episode_that_used_it() -> None:
    text = (
        "Episode 1 \treward:  \t-2900000 \tepsilon: \t1\n    Teacher 1 ...\n"
        "Episode 251 \treward:  \t-1200000 \tepsilon: \t1\n"
        "Episode 501 \treward:  \t5900000 \tepsilon: \t0.8\n"
        "Episode 751 \treward:  \t9000000 \tepsilon: \t0.28\n"
    )
    rewards, eps = fidelity.parse_original(text)
    assert rewards == [-2900000.0, -1200000.0, 5900000.0, 9000000.0]
    assert eps[:3] == [1.0, 0.8, 0.28]
    assert eps[3] != eps[3]  # the last episode's value is not printed: nan
