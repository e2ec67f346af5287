"""MLflow tracking (issue 29): ``edlc track`` and ``--track`` against a real local store.

The runs are read back with ``mlflow.search_runs`` and the client: params, metrics per episode
(``step = episode``), the report's run metrics, tags and artifacts. Tracking twice logs nothing
new; a tracking server that cannot be reached is a warning and exit 0, quickly.
"""

from __future__ import annotations

import hashlib
import json
import socket
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.experiment import RunConfig, run
from edlc.record import read_run
from edlc.sim.scenario import load_scenario

mlflow = pytest.importorskip("mlflow")
runner = CliRunner()
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _quiet_mlflow(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MLFLOW_DISABLE_TELEMETRY", "true")
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "0")
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_TIMEOUT", "3")
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.delenv("MLFLOW_EXPERIMENT_NAME", raising=False)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of two small runs (a sweep folder's shape): dp, and oracle with dp."""
    folder = tmp_path_factory.mktemp("track") / "sweep"
    sc = load_scenario("small", {"episodes": 3, "ticks": 10})
    run(RunConfig(scenario=sc, teachers=("dp",)), folder / "a.mcap")
    run(RunConfig(scenario=sc, teachers=("oracle", "dp")), folder / "b.mcap")
    return folder


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _uri(tmp: Path) -> str:
    return f"sqlite:///{tmp / 'mlflow.db'}"


def test_track_logs_params_stepped_metrics_tags_and_artifacts(runs, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the store's artifacts go next to it
    uri = _uri(tmp_path)
    r = runner.invoke(app, ["track", str(runs), "--tracking-uri", uri, "--experiment", "t"])
    assert r.exit_code == 0, r.output
    assert "2 logged, 0 tracked already" in r.stdout
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)  # what mlflow.search_runs reads
    frame = mlflow.search_runs(experiment_names=["t"])
    assert len(frame) == 2 and set(frame["status"]) == {"FINISHED"}
    row = frame[frame["tags.mlflow.runName"] == "a"].iloc[0]
    path = runs / "a.mcap"
    assert row["tags.edlc.sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    info = read_run(path, topics=[], warn=False).info
    assert row["tags.edlc.design_digest"] == info.design_digest
    assert row["tags.edlc.format"] == str(info.format)
    assert row["tags.edlc.version"] == info.versions["edlc"]
    if (REPO / ".git").exists():
        assert len(row["tags.edlc.git_commit"]) == 40
    assert row["params.scenario.robots"] == "5"
    assert row["params.scenario.episodes"] == "3"
    assert row["params.scenario.victims.dropoff_reward"] == "10000.0"
    assert row["params.teachers"] == "dp"
    assert row["params.teacher.dp.spec"] == "dp"
    assert row["params.teacher.dp.version"] == "builtin"
    client = mlflow.tracking.MlflowClient(uri)
    run_id = row["run_id"]
    history = client.get_metric_history(run_id, "dp/reward")
    episodes = read_run(path).frame("/episodes")
    assert [m.step for m in history] == [1, 2, 3]
    assert [m.value for m in history] == pytest.approx(list(episodes["reward"]))
    assert [m.step for m in client.get_metric_history(run_id, "swarm0/reward")] == [1, 2, 3]
    assert row["metrics.report/teacher/dp/reward_mean"] == pytest.approx(episodes["reward"].mean())
    b = frame[frame["tags.mlflow.runName"] == "b"].iloc[0]
    assert b["params.teachers"] == "oracle,dp"
    assert len(client.get_metric_history(b["run_id"], "oracle/epsilon")) == 3
    top = {a.path for a in client.list_artifacts(run_id)}
    assert top == {"recording", "report"}
    assert "report/index.html" in {a.path for a in client.list_artifacts(run_id, "report")}
    local = Path(client.download_artifacts(run_id, "recording/a.mcap", str(tmp_path)))
    assert local.read_bytes() == path.read_bytes()
    # twice: nothing new (a run is its sha256)
    r = runner.invoke(
        app, ["track", str(runs / "a.mcap"), "--tracking-uri", uri, "--experiment", "t"]
    )
    assert r.exit_code == 0 and "0 logged, 1 tracked already" in r.stdout, r.output
    assert len(mlflow.search_runs(experiment_names=["t"])) == 2
    assert len(client.get_metric_history(run_id, "dp/reward")) == 3


def test_no_upload_tags_the_uri_and_a_ledger_names_its_runs(runs, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    uri = _uri(tmp_path)
    ledger = tmp_path / "cycle" / "ledger.json"
    ledger.parent.mkdir()
    ledger.write_text(json.dumps([{"iteration": 1, "run": str(runs / "b.mcap")}]))
    r = runner.invoke(
        app, ["track", str(ledger), "--tracking-uri", uri, "--no-upload", "--no-plots", "--json"]
    )
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert data["ok"] and [x["status"] for x in data["runs"]] == ["logged"]
    client = mlflow.tracking.MlflowClient(uri)
    run_id = data["runs"][0]["run_id"]
    got = client.get_run(run_id)
    assert got.data.tags["edlc.mcap_uri"] == (runs / "b.mcap").resolve().as_uri()
    assert {a.path for a in client.list_artifacts(run_id)} == {"report"}
    assert got.info.experiment_id == client.get_experiment_by_name("edlc").experiment_id


def test_an_unreachable_server_warns_and_exits_0_fast(runs, tmp_path):
    uri = f"http://127.0.0.1:{_closed_port()}"
    started = time.perf_counter()
    r = runner.invoke(app, ["track", str(runs / "a.mcap"), "--tracking-uri", uri])
    assert r.exit_code == 0, r.output
    assert time.perf_counter() - started < 30
    assert "warning: tracking server" in r.stderr and "not usable" in r.stderr
    assert "rerun this command" in r.stderr
    assert "0 logged" in r.stdout and "1 not logged" in r.stdout


def test_simulate_track_with_the_server_down_keeps_the_run(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"http://127.0.0.1:{_closed_port()}")
    out = tmp_path / "s.mcap"
    r = runner.invoke(
        app,
        [
            "simulate",
            "-s",
            "small",
            "--episodes",
            "2",
            "--ticks",
            "10",
            "-o",
            str(out),
            "-q",
            "--track",
        ],
    )
    assert r.exit_code == 0, r.output
    assert out.exists() and "warning" in r.stderr and f"edlc track {out}" in r.stderr
    r = runner.invoke(app, ["simulate", "-s", "small", "--no-record", "--track"])
    assert r.exit_code == 2 and "--track needs the recording" in r.stderr


def test_sweep_track_logs_every_point(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    uri = _uri(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    monkeypatch.setenv("MLFLOW_EXPERIMENT_NAME", "tiny")
    spec = REPO / "datasets" / "sweeps" / "tiny.toml"
    out = tmp_path / "tiny"
    r = runner.invoke(app, ["sweep", str(spec), "-o", str(out), "--workers", "1", "-q", "--track"])
    assert r.exit_code == 0, r.output
    frame = mlflow.search_runs(experiment_names=["tiny"])
    points = sorted(p.stem for p in out.glob("*.mcap"))
    assert len(points) == 4 and sorted(frame["tags.mlflow.runName"]) == points


def test_bad_targets_are_one_line_errors(tmp_path):
    for target, message in (
        (tmp_path / "none.mcap", "no such file"),
        (tmp_path, "a folder without run files"),
    ):
        r = runner.invoke(app, ["track", str(target), "--tracking-uri", _uri(tmp_path)])
        assert r.exit_code == 1 and message in r.stderr, r.output
        assert r.stderr.count("\n") == 1


def test_cycle_track_logs_the_ledgers_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", _uri(tmp_path))
    args = ["cycle", "-s", "small", "--iterations", "2", "--episodes", "2", "--ticks", "10"]
    args += ["--registry", str(tmp_path / "reg"), "-o", str(tmp_path / "runs"), "-q", "--track"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    assert "2 logged" in r.stderr
    frame = mlflow.search_runs(experiment_names=["edlc"])
    ledger = json.loads((tmp_path / "runs" / "ledger.json").read_text())
    assert sorted(frame["tags.mlflow.runName"]) == sorted(Path(e["run"]).stem for e in ledger)
    # the registry versions the runs used
    assert set(frame["params.teacher.dp.version"]) == {e["deployed"] for e in ledger}
