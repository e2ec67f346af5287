"""``edlc info`` and ``edlc recover`` through typer's CliRunner, including the error paths."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from record_synth import write_run
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.record import read_run

runner = CliRunner()


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("cli")
    full = d / "run.mcap"
    sizes: dict[int, int] = {}
    write_run(full, seed=4, on_flush=lambda t: sizes.__setitem__(t, full.stat().st_size))
    cut = d / "cut.mcap"
    first_flush = min(sizes.values())
    cut.write_bytes(full.read_bytes()[: first_flush + 100])  # episode 0 + a torn record
    text = d / "notes.txt"
    text.write_text("not an mcap file\n")
    return {"full": full, "cut": cut, "text": text, "dir": d}


def test_info_text(files: dict[str, Path]) -> None:
    r = runner.invoke(app, ["info", str(files["full"])])
    assert r.exit_code == 0, r.output
    out = r.stdout
    assert "complete" in out and "ticks     18 (0..17)" in out and "episodes  3" in out
    assert "/swarm/state" in out and "edlc.SwarmState" in out and "36" in out
    assert "teachers  dp 3, oracle 1" in out and "episode rewards" in out
    assert "scenario.toml" in out and r.stderr == ""


def test_info_json(files: dict[str, Path]) -> None:
    r = runner.invoke(app, ["info", str(files["full"]), "--json"])
    assert r.exit_code == 0
    s = json.loads(r.stdout)
    run = read_run(files["full"])
    assert s["complete"] and s["ticks"] == 18 and s["episodes"] == 3
    assert s["duration_s"] == pytest.approx(1.7)
    assert {t["topic"]: t["count"] for t in s["topics"]} == {
        t: i.count for t, i in run.topics.items()
    }
    assert s["run"]["seed"] == 4 and s["run"]["config"]["robots"] == 4
    assert s["teachers"] == {"dp": "3", "oracle": "1"}
    rewards = {r["teacher"]: r for r in s["episode_rewards"]}
    ep = run.frame("/episodes")
    assert rewards["dp"]["episodes"] == 3
    assert rewards["dp"]["mean"] == pytest.approx(ep[ep.teacher == "dp"].reward.mean())
    assert s["status"] == "complete"


def test_info_on_truncated_file_warns_and_reports_what_it_read(files: dict[str, Path]) -> None:
    r = runner.invoke(app, ["info", str(files["cut"]), "--json"])
    assert r.exit_code == 0
    assert r.stderr.startswith("warning: ") and "incomplete" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    s = json.loads(r.stdout)
    assert not s["complete"] and s["last_tick"] == 5 and s["episodes"] == 1
    assert s["status"].startswith("unfinished")
    text = runner.invoke(app, ["info", str(files["cut"])])
    assert text.exit_code == 0 and "INCOMPLETE" in text.stdout


def test_info_errors(files: dict[str, Path]) -> None:
    r = runner.invoke(app, ["info", str(files["text"])])
    assert r.exit_code == 1
    assert r.stderr.strip() == f"error: {files['text']} is not an MCAP file"
    missing = runner.invoke(app, ["info", str(files["dir"] / "missing.mcap")])
    assert missing.exit_code == 2


def test_recover_truncated(files: dict[str, Path]) -> None:
    out = files["dir"] / "fixed.mcap"
    r = runner.invoke(app, ["recover", str(files["cut"]), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "saved" in r.stdout and "ticks (last tick 5)" in r.stdout and "lost:" in r.stdout
    fixed = read_run(out)
    assert fixed.complete and fixed.last_tick == 5
    n = sum(i.count for i in fixed.topics.values())
    assert f"saved {n} messages" in r.stdout
    again = runner.invoke(app, ["recover", str(files["cut"]), "-o", str(out)])
    assert again.exit_code == 1 and "exists; pass --force" in again.stderr
    forced = runner.invoke(app, ["recover", str(files["cut"]), "-o", str(out), "--force"])
    assert forced.exit_code == 0


def test_recover_complete_file_and_errors(files: dict[str, Path]) -> None:
    out = files["dir"] / "copy.mcap"
    r = runner.invoke(app, ["recover", str(files["full"]), "-o", str(out)])
    assert r.exit_code == 0 and "nothing lost" in r.stdout
    assert read_run(out).frame("/swarm/state").equals(read_run(files["full"]).frame("/swarm/state"))
    bad = runner.invoke(app, ["recover", str(files["text"]), "-o", str(files["dir"] / "x.mcap")])
    assert bad.exit_code == 1 and "is not an MCAP file" in bad.stderr
    same = runner.invoke(app, ["recover", str(files["full"]), "-o", str(files["full"]), "--force"])
    assert same.exit_code == 1 and "is the input" in same.stderr
    usage = runner.invoke(app, ["recover", str(files["full"])])
    assert usage.exit_code == 2
