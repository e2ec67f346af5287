"""``edlc report``: several runs, error paths (one line, exit 1), truncated files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.writer import Writer
from typer.testing import CliRunner

from edlc.cli.app import app

FIXTURE = Path(__file__).resolve().parents[2] / "datasets" / "fixtures" / "report" / "run.mcap"

runner = CliRunner()


def one_line_error(result, *words: str) -> None:
    assert result.exit_code == 1, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for word in words:
        assert word in lines[0]
    assert "Traceback" not in result.output


def test_several_runs_give_sections_and_a_combined_table(report):
    out, r = report
    assert r.exit_code == 0, r.output
    assert "all runs" in r.stdout
    assert {p.name for p in out.iterdir() if p.is_dir()} == {"run", "separate"}
    html = (out / "index.html").read_text()
    for d in ("run", "separate"):
        assert f'src="{d}/reward.png"' in html
    assert 'src="rewards.png"' in html and (out / "rewards.png").stat().st_size > 1000
    summary = json.loads((out / "summary.json").read_text())
    assert [s["run"] for s in summary] == ["run", "separate"]
    sep = summary[1]
    assert sep["mix"] is False and set(sep["swarms"]) == {"0", "1"}
    assert sep["damage_after"] == [] and sep["teachers"]["dp"]["recovery_episodes"] == []
    # one teacher per swarm: the teacher's reward is its swarm's total reward
    for teacher in ("oracle", "dp"):
        t = sep["teachers"][teacher]
        s = sep["swarms"][str(t["swarm"])]
        assert s["teachers"] == [teacher]
        assert s["reward_mean"] == pytest.approx(t["reward_mean"])
        assert t["follow_share"] == pytest.approx(1.0, abs=0.25)


def test_missing_file(tmp_path):
    r = runner.invoke(app, ["report", str(tmp_path / "nope.mcap"), "--out", str(tmp_path)])
    one_line_error(r, "nope.mcap")


def test_not_an_mcap_file(tmp_path):
    bad = tmp_path / "notes.mcap"
    bad.write_text("hello, not mcap\n")
    one_line_error(
        runner.invoke(app, ["report", str(bad), "--out", str(tmp_path / "r")]),
        "notes.mcap",
        "not an MCAP file",
    )
    assert not (tmp_path / "r").exists()  # nothing written for a bad input


def test_a_directory(tmp_path):
    one_line_error(
        runner.invoke(app, ["report", str(tmp_path), "--out", str(tmp_path / "r")]), "directory"
    )


def test_mcap_that_is_not_an_edlc_run(tmp_path):
    path = tmp_path / "other.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        schema = w.register_schema("raw", "jsonschema", b"{}")
        channel = w.register_channel("/other", "json", schema)
        w.add_message(channel, log_time=0, data=b"{}", publish_time=0)
        w.finish()
    one_line_error(
        runner.invoke(app, ["report", str(path), "--out", str(tmp_path / "r")]),
        "other.mcap",
        "/episodes",
    )


def test_same_run_twice_gets_two_directories(tmp_path):
    r = runner.invoke(
        app, ["report", str(FIXTURE), str(FIXTURE), "--out", str(tmp_path), "--no-plots", "--json"]
    )
    assert r.exit_code == 0, r.output
    assert {p.name for p in tmp_path.iterdir() if p.is_dir()} == {"run", "run-2"}
    assert [d["run"] for d in json.loads(r.stdout)] == ["run", "run"]


def test_out_is_a_file_is_a_usage_error(tmp_path):
    target = tmp_path / "taken"
    target.write_text("x")
    r = runner.invoke(app, ["report", str(FIXTURE), "--out", str(target)])
    assert r.exit_code == 2 and "'--out'" in r.output


def test_unwritable_out_is_one_line(tmp_path):
    (tmp_path / "taken").write_text("x")
    r = runner.invoke(
        app, ["report", str(FIXTURE), "--out", str(tmp_path / "taken" / "sub"), "--no-plots"]
    )
    one_line_error(r, "taken")


def test_no_run_is_a_usage_error():
    assert runner.invoke(app, ["report"]).exit_code == 2


def test_truncated_run_is_reported_with_a_warning(tmp_path):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(FIXTURE.read_bytes()[: FIXTURE.stat().st_size // 2])
    r = runner.invoke(
        app, ["report", str(cut), "--out", str(tmp_path / "r"), "--no-plots", "--json"]
    )
    assert r.exit_code == 0, r.output
    assert "warning:" in r.stderr and "incomplete" in r.stderr
    data = json.loads(r.stdout)
    episodes = {row["episode"] for row in data[0]["tables"]["episodes"]}
    assert 1 in episodes and len(episodes) < 10


def test_report_is_listed_in_help():
    r = runner.invoke(app, ["report", "--help"])
    assert r.exit_code == 0 and "--out" in r.stdout and "--json" in r.stdout


def test_run_cut_before_the_first_episode_ended(tmp_path):
    cut = tmp_path / "early.mcap"
    cut.write_bytes(FIXTURE.read_bytes()[: FIXTURE.stat().st_size // 20])
    r = runner.invoke(app, ["report", str(cut), "--out", str(tmp_path / "r")])
    one_line_error(r, "early.mcap", "no complete episode", "incomplete")
