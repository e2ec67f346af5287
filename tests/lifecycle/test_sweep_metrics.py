"""A sweep point's metrics from memory (what its run kept while recording) equal the file's."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from edlc.experiment import RunConfig, run
from edlc.lifecycle.sweep import metrics as sweep_metrics
from edlc.lifecycle.sweep import run as sweep_run
from edlc.lifecycle.sweep.metrics import point_metrics, tapped_metrics
from edlc.lifecycle.sweep.spec import load_sweep
from edlc.lifecycle.sweep.tap import KEPT_SCHEMAS, RunTap, TapError
from edlc.record import read_run
from edlc.record import schemas as S
from edlc.sim.scenario import load_scenario

SMALL = {"robots": 5, "episodes": 10, "ticks": 30, "seed": 3}

Case = tuple[str, tuple[str, ...], bool, dict[str, Any], bool]
"""Scenario, teachers, mix, overrides, trace_xbt."""
CASES: dict[str, Case] = {
    "static": ("small", ("dp",), False, {}, False),
    "catastrophic": (
        "paper-catastrophic",
        ("oracle",),
        False,
        {"damage.0.after_episode": 4},
        False,
    ),
    "gradual": ("paper-gradual", ("dp",), False, {"damage.0.every": 3}, False),
    "two-swarms-damaged": (
        "paper-catastrophic",
        ("oracle", "dp"),
        False,
        {"damage.0.after_episode": 1},
        False,
    ),
    "mix": ("small", ("oracle", "dp"), True, {}, False),
    "mix-same-spec-damaged": ("paper-gradual", ("dp", "dp"), True, {"damage.0.every": 3}, False),
    "mix-noisy-traced": (
        "small",
        ("braggart", "dp"),
        True,
        {"channel.noise": 0.2, "students.crossover": True},
        True,
    ),
    "rl-q-traced": ("small", ("dp",), False, {"students.controller": "q"}, True),
}


def _tapped_run(tmp_path: Path, case: str) -> tuple[Path, RunTap, RunConfig]:
    scenario, teachers, mix, overrides, trace = CASES[case]
    config = RunConfig(
        scenario=load_scenario(scenario, {**SMALL, **overrides}),
        teachers=teachers,
        mix=mix,
        trace_xbt=trace,
    )
    path = tmp_path / f"{case}.mcap"
    tap = RunTap()
    run(config, path, recorder=tap.recorder)
    return path, tap, config


def _latest(frame: pd.DataFrame, by: str | None) -> pd.DataFrame:
    """The rows of the latest tick (of each ``by`` value): all a snapshot topic keeps."""
    last = frame.groupby(by)["tick"].transform("max") if by else frame["tick"].max()
    return frame[frame["tick"] == last].reset_index(drop=True)


@pytest.mark.parametrize("case", list(CASES))
def test_metrics_from_memory_are_the_metrics_read_from_the_recording(tmp_path, case):
    path, tap, config = _tapped_run(tmp_path, case)
    in_memory = tapped_metrics(tap, path)
    from_file = point_metrics(path)
    assert json.dumps(in_memory, sort_keys=True) == json.dumps(from_file, sort_keys=True)
    assert in_memory["teachers"] and in_memory["episodes"]
    # the recording is the one a plain run writes
    plain = tmp_path / "plain.mcap"
    run(config, plain)
    assert path.read_bytes() == plain.read_bytes()
    # every kept column is the reader's, value and dtype (snapshots: the latest only)
    kept, recorded = tap.run(path), read_run(path)
    assert set(kept.topics) == {
        t for t, info in recorded.topics.items() if info.schema in KEPT_SCHEMAS
    }
    for topic, schema in kept.topics.items():
        mine = kept.frame(topic)
        theirs = recorded.frame(topic)[list(mine.columns)]
        if schema == "edlc.GraphSnapshot":
            theirs = _latest(theirs, None)
        elif schema == "edlc.TeacherModel":
            theirs = _latest(theirs, "teacher")
        pd.testing.assert_frame_equal(mine, theirs, check_exact=True, obj=topic)


def test_damage_and_tracing_reach_the_metrics(tmp_path):
    """The cases above exercise what they claim: damage events, several swarms, a trace."""
    _, tap, _ = _tapped_run(tmp_path, "two-swarms-damaged")
    metrics = tapped_metrics(tap)
    assert set(metrics["teachers"]) == {"oracle", "dp"}
    assert "recovery_1" in metrics["teachers"]["dp"]
    _, tap, _ = _tapped_run(tmp_path, "mix-noisy-traced")
    kept = tap.run()
    assert kept.topics_with_schema("edlc.XbtTrace") == ["/xbt/trace"]
    assert "xbt_failed_total" in tapped_metrics(tap)["teachers"]["braggart+dp"]


def _tiny_point(tmp_path: Path):
    spec = tmp_path / "spec.toml"
    spec.write_text(
        'output = "out"\n[grid]\nscenario = ["paper-catastrophic"]\nseed = [1]\n'
        'teacher = ["oracle,dp"]\nmix = [true]\n'
        '[overrides]\nepisodes = 6\nticks = 20\nrobots = 4\n"damage.0.after_episode" = 3\n',
        "utf-8",
    )
    sweep = load_sweep(spec)
    (point,) = sweep.points
    return sweep, point


def test_a_worker_does_not_read_its_recording_back(tmp_path, monkeypatch):
    sweep, point = _tiny_point(tmp_path)
    out = sweep.path(point)
    out.parent.mkdir(parents=True)

    def no_reading(path):
        raise AssertionError(f"read back {path}")

    monkeypatch.setattr(sweep_metrics, "_read", no_reading)
    written = sweep_run.execute_point(point, str(out))
    transferred = sweep_run.execute_point(point, None)  # Dask --transfer: bytes, no file
    monkeypatch.undo()
    assert written.status == transferred.status == "ok"
    assert transferred.data == out.read_bytes()
    expected = json.dumps(point_metrics(out), sort_keys=True)
    assert json.dumps(written.metrics, sort_keys=True) == expected
    assert json.dumps(transferred.metrics, sort_keys=True) == expected


def test_a_worker_falls_back_to_the_recording(tmp_path, monkeypatch):
    sweep, point = _tiny_point(tmp_path)
    out = sweep.path(point)
    out.parent.mkdir(parents=True)

    def broken(tap, path=None):
        raise TapError("kept badly")

    monkeypatch.setattr(sweep_metrics, "tapped_metrics", broken)
    outcome = sweep_run.execute_point(point, str(out))
    assert outcome.status == "ok"
    assert outcome.metrics == point_metrics(out)


def test_a_kept_schema_written_another_way_is_refused(tmp_path):
    tap = RunTap()
    with tap.recorder(tmp_path / "x.mcap", dt_ns=1_000_000) as rec:
        rec.episode_summary(0, episode=1, teacher="dp", reward=-1.5)
        with pytest.raises(TapError, match="not closed"):
            tap.run()
        rec.write(S.EPISODES_TOPIC, S.EpisodeSummary(episode=2, teacher="dp", reward=-2.0), 1)
    with pytest.raises(TapError, match="/episodes"):
        tap.run()


def test_only_the_latest_snapshots_are_kept(tmp_path):
    tap = RunTap()
    src, dst, x, y = [0, 1], [1, 0], [0.0, 1.0], [0.0, 0.0]
    with tap.recorder(tmp_path / "x.mcap", dt_ns=1_000_000) as rec:
        for tick, c in ((0, 1.0), (10, 2.0), (10, 3.0)):  # two snapshots at tick 10
            rec.graph(
                tick, episode=1, reason="r", node_x=x, node_y=y, edge_src=src, edge_dst=dst,
                edge_cost=[c, c],
            )  # fmt: skip
        for tick, name in ((0, "dp"), (0, "oracle"), (10, "dp")):
            rec.teacher_model(
                tick, episode=1, teacher=name, version="1", epsilon=0.1, edge_src=src,
                edge_dst=dst, edge_cost=[float(tick), 1.0],
            )  # fmt: skip
    kept = tap.run()
    graph = kept.frame(S.GRAPH_TOPIC)
    assert graph["edge_cost"].tolist() == [2.0, 2.0, 3.0, 3.0]
    assert kept.frame(S.GRAPH_TOPIC, "edges") is graph
    assert kept.frame(S.model_topic("dp"))["tick"].tolist() == [10, 10]
    assert kept.frame(S.model_topic("oracle"))["tick"].tolist() == [0, 0]
    assert kept.topics_with_schema("edlc.TeacherModel") == [
        "/teachers/dp/model",
        "/teachers/oracle/model",
    ]
    assert graph["edge_src"].dtype == np.int32
