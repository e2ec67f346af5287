"""The pure measures of edlc.feedback.measures on constructed cases."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from edlc.feedback.measures import (
    damage_events,
    edge_stats,
    edges_wrong,
    recovery,
    recovery_rows,
    xbt_failures,
)


def series(values, first=1):
    return pd.Series(values, index=range(first, first + len(values)), dtype=float)


# -- recovery ----------------------------------------------------------------------------------
def test_recovery_constructed_case():
    # episodes 1..5 at 100 (level 100, threshold 90); damage after 5; back to >= 90 in episode 9
    r = series([100, 100, 100, 100, 100, 10, 40, 80, 95, 100])
    out = recovery(r, 5)
    assert out["pre_level"] == 100 and out["threshold"] == pytest.approx(90)
    assert out["first_after"] == 10 and out["worst_after"] == 10
    assert out["recovered_episode"] == 9 and out["episodes_to_recover"] == 4


def test_recovery_uses_only_the_five_episodes_before():
    # episodes 1..3 are terrible and must not lower the level: 4..8 at 200 -> threshold 180
    r = series([-1e6, -1e6, -1e6, 200, 200, 200, 200, 200, 170, 179.9, 180])
    out = recovery(r, 8)
    assert out["pre_level"] == 200 and out["recovered_episode"] == 11
    assert out["episodes_to_recover"] == 3


def test_recovery_exactly_at_threshold_counts_and_next_episode_is_one():
    r = series([50, 50, 50, 50, 50, 45])
    assert recovery(r, 5)["episodes_to_recover"] == 1


def test_recovery_never():
    r = series([100] * 5 + [10, 20, 30])
    out = recovery(r, 5)
    assert out["recovered_episode"] is None and out["episodes_to_recover"] is None
    assert out["worst_after"] == 10


def test_recovery_stops_at_until():
    r = series([100] * 5 + [10, 20, 95])
    assert recovery(r, 5, until=7)["recovered_episode"] is None
    assert recovery(r, 5, until=8)["recovered_episode"] == 8


def test_recovery_negative_level_means_within_ten_percent():
    r = series([-100] * 5 + [-500, -111, -109])
    out = recovery(r, 5)
    assert out["threshold"] == pytest.approx(-110)
    assert out["recovered_episode"] == 8


def test_recovery_without_episodes_before():
    out = recovery(series([5, 6, 7], first=3), 2)
    assert math.isnan(out["pre_level"]) and out["recovered_episode"] is None


@settings(max_examples=60, deadline=None)
@given(
    level=st.floats(1.0, 1e5),
    before=st.integers(1, 8),
    low=st.integers(0, 6),
    drop=st.floats(0.0, 0.85),
)
def test_recovery_property(level, before, low, drop):
    """A constant level, ``low`` episodes at ``drop`` x level, then the level again."""
    values = [level] * before + [drop * level] * low + [level] * 3
    out = recovery(series(values), before)
    assert out["pre_level"] == pytest.approx(level)
    assert out["episodes_to_recover"] == low + 1
    assert out["recovered_episode"] == before + low + 1


def test_recovery_rows_search_until_next_damage():
    damage = pd.DataFrame({"after_episode": [5, 8], "kind": ["periodic", "periodic"]})
    r = series([100] * 5 + [0, 0, 0] + [100] * 2)
    rows = recovery_rows([({"teacher": "dp"}, r)], damage)
    assert [x["teacher"] for x in rows] == ["dp", "dp"]
    assert rows[0]["recovered_episode"] is None  # only episodes 6..8 count for damage 0
    assert rows[1]["pre_level"] == pytest.approx(40) and rows[1]["recovered_episode"] == 9


# -- damage events -----------------------------------------------------------------------------
def test_damage_events_from_recorded_events():
    events = pd.DataFrame(
        {
            "tick": [500, 250],
            "episode": [11, 6],
            "kind": ["periodic", "periodic"],
            "edges_removed": [3, 4],
            "edges_added": [1, 2],
            "cost_noise": [0.25, 0.25],
        }
    )
    d = damage_events(events)
    assert list(d["after_episode"]) == [5, 10] and list(d["damage"]) == [0, 1]
    assert list(d["edges_removed"]) == [4, 3]


def test_damage_events_from_schedule_when_no_topic():
    scenario = {
        "episodes": 30,
        "damage": [{"every": 10, "cost_noise": 0.1}, {"after_episode": 15, "cost_noise": 0.5}],
    }
    d = damage_events(None, scenario)
    assert list(d["after_episode"]) == [10, 15, 20]
    assert list(d["kind"]) == ["periodic", "catastrophic", "periodic"]
    assert damage_events(None, {"episodes": 3}).empty


# -- wrong edges -------------------------------------------------------------------------------
def edges(rows):
    return pd.DataFrame(rows, columns=["edge_src", "edge_dst", "edge_cost"])


def test_edges_wrong_known_missing_phantom_and_cost():
    truth = edges([(0, 1, 10.0), (1, 0, 10.0), (1, 2, 5.0), (2, 1, 5.0), (0, 2, 7.0)])
    model = edges([(0, 1, 10.0), (1, 0, 10.0), (1, 2, 8.0), (2, 1, 5.5), (2, 0, 3.0)])
    w = edges_wrong(model, truth)
    assert list(w["kind"]) == ["missing", "phantom", "cost", "cost"]
    assert (w.iloc[0]["src"], w.iloc[0]["dst"], w.iloc[0]["true_cost"]) == (0, 2, 7.0)
    assert math.isnan(w.iloc[0]["model_cost"])
    assert (w.iloc[1]["src"], w.iloc[1]["dst"], w.iloc[1]["model_cost"]) == (2, 0, 3.0)
    assert (w.iloc[2]["src"], w.iloc[2]["dst"]) == (1, 2)  # the largest cost error first
    assert w.iloc[2]["error"] == pytest.approx(3.0) and w.iloc[3]["error"] == pytest.approx(0.5)
    s = edge_stats(model, truth)
    assert s["missing_edges"] == 1 and s["phantom_edges"] == 1 and s["common_edges"] == 4
    assert s["cost_mae"] == pytest.approx(3.5 / 4) and s["cost_max_error"] == pytest.approx(3)


def test_edges_wrong_identical_model_is_empty():
    truth = edges([(0, 1, 1.5), (1, 0, 1.5)])
    assert edges_wrong(truth.copy(), truth).empty
    assert edge_stats(truth, truth)["cost_mae"] == 0


@settings(max_examples=30, deadline=None)
@given(st.data())
def test_edges_wrong_counts_property(data):
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    n = data.draw(st.integers(2, 8))
    pairs = [(a, b) for a in range(n) for b in range(n) if a != b]
    t_mask, m_mask = rng.random(len(pairs)) < 0.5, rng.random(len(pairs)) < 0.5
    truth = edges([(a, b, 1.0) for (a, b), k in zip(pairs, t_mask, strict=True) if k])
    model = edges([(a, b, 1.0) for (a, b), k in zip(pairs, m_mask, strict=True) if k])
    w = edges_wrong(model, truth)
    assert (w["kind"] == "missing").sum() == (t_mask & ~m_mask).sum()
    assert (w["kind"] == "phantom").sum() == (m_mask & ~t_mask).sum()
    assert not (w["kind"] == "cost").any()


# -- XBT failures ------------------------------------------------------------------------------
def test_xbt_failures_counts_failed_visits_per_node():
    trace = pd.DataFrame(
        {
            "swarm": [0, 0, 0, 0, 0, 1],
            "node": pd.Categorical(["a/move", "a/move", "a", "a/move", "a", "a"]),
            "status": pd.Categorical(
                ["failed", "failed", "succeeded", "running", "failed", "failed"],
                categories=["inactive", "succeeded", "failed", "running"],
            ),
        }
    )
    x = xbt_failures(trace, by=("swarm",))
    assert list(zip(x["swarm"], x["node"], x["failed"], x["visits"], strict=True)) == [
        (0, "a/move", 2, 3),
        (0, "a", 1, 2),
        (1, "a", 1, 1),
    ]
    assert x.iloc[0]["running"] == 1 and x.iloc[0]["failed_share"] == pytest.approx(2 / 3)
    assert xbt_failures(trace.iloc[:0]).empty
