"""Sweeps that run: Dask vs one-by-one bytes, resume, isolated failures, aggregation."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pandas as pd
import pytest
from scipy import stats

from edlc.experiment import RunConfig, run
from edlc.lifecycle.sweep import Backend, error_path, load_sweep, run_sweep, survey
from edlc.sim.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "datasets" / "sweeps" / "tiny.toml"
SERIAL = Backend.pool(0)  # in this process: the fastest way to run tiny points


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    )
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def one_by_one(tmp_path_factory):
    """The tiny sweep's points run serially with edlc.experiment.run (no sweep code)."""
    folder = tmp_path_factory.mktemp("serial")
    out = {}
    for seed in (0, 1):
        for teacher in ("oracle", "dp"):
            sc = load_scenario("small", {"episodes": 2, "ticks": 20, "robots": 3, "seed": seed})
            path = folder / f"{teacher}-{seed}.mcap"
            run(RunConfig(scenario=sc, teachers=(teacher,)), path)
            out[f"small__teacher-{teacher}__seed-{seed}"] = path.read_bytes()
    return out


def spec(tmp_path: Path, grid: str, overrides: str = "episodes = 2\nticks = 20\nrobots = 3\n"):
    path = tmp_path / "spec.toml"
    path.write_text(f'output = "out"\n[grid]\n{grid}\n[overrides]\n{overrides}', "utf-8")
    return load_sweep(path)


def mtimes(folder: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in folder.glob("*.mcap")}


def test_dask_sweep_gives_the_bytes_of_one_by_one_runs(tmp_path, client, one_by_one):
    sweep = load_sweep(TINY, output=tmp_path / "dask")
    result = run_sweep(sweep, Backend.dask(client=client))
    assert result.counts() == {"ok": 4}
    assert not result.interrupted
    for point in sweep.points:
        assert sweep.path(point).read_bytes() == one_by_one[point.name], point.name
    assert set(result.table["name"]) == set(one_by_one)
    assert (result.table["status"] == "ok").all()
    assert (result.table["wall_seconds"] > 0).all()
    assert client.scheduler_info()["workers"]  # the shared cluster is left running


def test_dask_transfer_mode_writes_the_same_bytes_here(tmp_path, client, one_by_one):
    sweep = load_sweep(TINY, output=tmp_path / "transfer")
    result = run_sweep(sweep, Backend.dask(client=client, transfer=True), write=False)
    assert result.counts() == {"ok": 4}
    for point in sweep.points:
        assert sweep.path(point).read_bytes() == one_by_one[point.name]
    assert not list((tmp_path / "transfer").glob("*.partial"))


def test_resume_runs_only_the_missing_points_on_a_pool(tmp_path, one_by_one):
    sweep = load_sweep(TINY, output=tmp_path / "out")
    first = run_sweep(sweep, Backend.pool(2), limit=2)
    assert [o.status for o in first.outcomes.values()] == ["ok", "ok", "pending", "pending"]
    assert list(first.table["status"]) == ["ok", "ok", "pending", "pending"]
    before = mtimes(sweep.output)
    assert len(before) == 2
    # an interrupted run of the third point: a .partial file (and no final file)
    third = sweep.path(sweep.points[2])
    third.with_name(third.name + ".partial").write_bytes(b"\x89MCAP0\r\n half a run")
    assert [s.state for s in survey(sweep)] == ["done", "done", "partial", "pending"]

    second = run_sweep(sweep, Backend.pool(2))
    assert [o.status for o in second.outcomes.values()] == ["skipped", "skipped", "ok", "ok"]
    after = mtimes(sweep.output)
    assert {k: after[k] for k in before} == before  # the done points were not written again
    assert not list(sweep.output.glob("*.partial"))
    for point in sweep.points:
        assert sweep.path(point).read_bytes() == one_by_one[point.name]
    # the table covers every point, old and new
    assert list(second.table["status"]) == ["skipped", "skipped", "ok", "ok"]
    assert second.table["reward_mean"].notna().all()


def test_a_changed_spec_reruns_its_points(tmp_path):
    sweep = spec(tmp_path, 'scenario = ["small"]\nseed = [0]')
    assert run_sweep(sweep, SERIAL, write=False).counts() == {"ok": 1}
    assert [s.state for s in survey(sweep)] == ["done"]
    changed = spec(
        tmp_path, 'scenario = ["small"]\nseed = [0]', "episodes = 3\nticks = 20\nrobots = 3\n"
    )
    assert [s.state for s in survey(changed)] == ["changed"]
    result = run_sweep(changed, SERIAL, write=False)
    assert result.counts() == {"ok": 1}
    assert int(result.table["episodes"].iloc[0]) == 3


def test_a_point_that_fails_while_running_fails_alone(tmp_path):
    # a registry teacher that no registry has: the point's config is valid, its run fails
    sweep = spec(
        tmp_path,
        'scenario = ["small"]\nseed = [0]\nteacher = ["dp", "ghost@1"]',
        "episodes = 2\nticks = 20\n",
    )
    good, bad = sweep.points
    stale = error_path(sweep.path(good))
    stale.parent.mkdir(parents=True)
    stale.write_text("an old failure\n")
    result = run_sweep(sweep, SERIAL)
    assert result.outcomes[good.name].status == "ok"
    assert result.outcomes[bad.name].status == "failed"
    assert not stale.exists()  # the point succeeded: its old error file is gone
    text = error_path(sweep.path(bad)).read_text().splitlines()
    assert "ghost" in text[0]
    assert any("Traceback" in line for line in text[1:])
    assert not sweep.path(bad).exists()
    table = pd.read_parquet(sweep.output / "results.parquet")
    rows = table.set_index("name")
    assert rows.loc[bad.name, "status"] == "failed"
    assert "ghost" in rows.loc[bad.name, "error"]
    assert rows.loc[good.name, "status"] == "ok"
    assert math.isnan(rows.loc[bad.name, "reward_mean"])
    assert pd.read_csv(sweep.output / "results.csv").shape[0] == 2
    # the failed point is run again (and fails again) next time; the good one is skipped
    again = run_sweep(sweep, SERIAL, write=False)
    assert {n: o.status for n, o in again.outcomes.items()} == {
        good.name: "skipped",
        bad.name: "failed",
    }


def test_summary_is_mean_std_and_t_interval_across_seeds(tmp_path):
    sweep = spec(tmp_path, 'scenario = ["small"]\nseed = [0, 1, 2]\nteacher = ["oracle,dp"]')
    result = run_sweep(sweep, SERIAL)
    table, summary = result.table, result.summary
    assert len(table) == 6  # 3 points x 2 teachers (one swarm each)
    assert set(summary["teacher"]) == {"oracle", "dp"}
    for _, row in summary.iterrows():
        values = table.loc[table["teacher"] == row["teacher"], "reward_last"].to_numpy()
        assert row["n"] == 3
        assert row["reward_last.mean"] == pytest.approx(values.mean())
        assert row["reward_last.std"] == pytest.approx(values.std(ddof=1))
        low, high = stats.t.interval(0.95, 2, loc=values.mean(), scale=stats.sem(values))
        assert (row["reward_last.ci_low"], row["reward_last.ci_high"]) == pytest.approx((low, high))
    saved = pd.read_csv(sweep.output / "summary.csv")
    assert list(saved["teacher"]) == list(summary["teacher"])
    png = (sweep.output / "reward.png").read_bytes()
    assert png.startswith(b"\x89PNG")
    # metrics came back from the worker and were cached: the table is rebuilt without runs
    assert len(list((sweep.output / ".metrics").glob("*.json"))) == 3
    os.utime(sweep.path(sweep.points[0]))  # a touched file: its cache entry is recomputed
    again = run_sweep(sweep, SERIAL, write=False)
    assert again.counts() == {"skipped": 3}
    pd.testing.assert_frame_equal(
        again.table.drop(columns=["status", "wall_seconds"]),
        table.drop(columns=["status", "wall_seconds"]),
    )


def test_mixed_swarm_has_a_row_for_its_total(tmp_path):
    sweep = spec(
        tmp_path, 'scenario = ["small"]\nseed = [0]\nteacher = ["oracle,dp"]\nmix = [true]'
    )
    result = run_sweep(sweep, SERIAL, write=False)
    rows = result.table.set_index("teacher")
    assert set(rows.index) == {"oracle", "dp", "oracle+dp"}
    assert rows.loc["oracle+dp", "reward_mean"] == pytest.approx(
        rows.loc["oracle", "reward_mean"] + rows.loc["dp", "reward_mean"]
    )


def test_plot_has_a_panel_for_points_with_a_parameter_only_some_set(tmp_path):
    """[[points]] with a parameter the grid lacks (NaN for the other points) still plot."""
    path = tmp_path / "spec.toml"
    path.write_text(
        'output = "out"\n[grid]\nscenario = ["small"]\nseed = [0]\nteacher = ["dp"]\n'
        "[overrides]\nepisodes = 2\nticks = 20\nrobots = 3\n"
        '[[points]]\nscenario = "small"\nteacher = "dp"\nseed = 0\n'
        '"students.fallback" = "first"\n'
        '[[points]]\nscenario = "small"\nteacher = "dp"\nseed = 0\n'
        '"students.loop_guard" = false\n',
        "utf-8",
    )
    sweep = load_sweep(path)
    result = run_sweep(sweep, SERIAL)  # (every point lacks one of the two: none was drawn)
    assert result.counts() == {"ok": 3}
    assert (sweep.output / "reward.png").read_bytes().startswith(b"\x89PNG")
