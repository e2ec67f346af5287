"""``edlc simulate`` through the real typer app, and what a failed or interrupted run leaves."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.experiment import RunConfig, RunInterrupted, run
from edlc.record import read_run
from edlc.sim.scenario import load_scenario

runner = CliRunner()


def simulate(*args: str):
    return runner.invoke(app, ["simulate", *args])


def test_quiet_run_writes_the_recording(here: Path) -> None:
    result = simulate("-s", "small", "--episodes", "2", "-o", "tmp/x.mcap", "--quiet")
    assert result.exit_code == 0, result.output
    assert result.stdout == "" and result.stderr == ""
    out = here / "tmp" / "x.mcap"
    assert out.is_file() and not list((here / "tmp").glob("x.mcap*.partial"))
    assert not (here / "tmp" / "x.mcap.lock").exists()
    rec = read_run(out)
    assert rec.complete and rec.episodes == 2
    assert rec.ticks == 2 * 50
    assert rec.config["scenario"]["name"] == "small"


def test_json_summary_parses(here: Path) -> None:
    result = simulate(
        "-s",
        "small",
        "--episodes",
        "2",
        "--robots",
        "3",
        "-o",
        "r.mcap",
        "--json",
        "-t",
        "oracle,dp",
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["path"] == "r.mcap" and (here / "r.mcap").is_file()
    assert summary["ticks"] == 100
    assert summary["robot_ticks"] == 100 * 3 * 2  # one swarm per teacher
    assert set(summary["rewards"]) == {"oracle", "dp"}
    assert all(len(v) == 2 for v in summary["rewards"].values())
    rewards = read_run(here / "r.mcap").frame("/episodes")
    for name, values in summary["rewards"].items():
        assert rewards[rewards["teacher"] == name]["reward"].tolist() == pytest.approx(values)


def test_default_output_path(here: Path) -> None:
    result = simulate("-s", "small", "--episodes", "1", "--seed", "3", "-q")
    assert result.exit_code == 0, result.output
    assert (here / "runs" / "small-dp-s3.mcap").is_file()


def test_the_summary_table_is_printed(here: Path) -> None:
    result = simulate("-s", "small", "--episodes", "2", "-o", "s.mcap")
    assert result.exit_code == 0, result.output
    assert "total reward per episode" in result.stdout and "s.mcap" in result.stdout


def test_a_scenario_with_no_robots_is_a_one_line_error(here: Path) -> None:
    (here / "bad.toml").write_text('base = "small"\nrobots = 0\n')
    result = simulate("-s", "bad.toml", "-o", "x.mcap", "-q")
    assert result.exit_code == 1
    assert result.stderr.splitlines() == ["error: bad.toml: robots: must be > 0"]
    assert not (here / "x.mcap").exists() and not list(here.glob("x.mcap*.partial"))


def test_an_unknown_teacher_is_a_one_line_error_and_leaves_the_old_file(here: Path) -> None:
    old = here / "x.mcap"
    old.write_bytes(b"a good old recording")
    result = simulate("-s", "small", "-t", "bogus", "-o", "x.mcap")
    assert result.exit_code == 1
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: unknown teacher 'bogus'")
    assert old.read_bytes() == b"a good old recording"
    assert not list(here.glob("x.mcap*.partial")) and not (here / "x.mcap.lock").exists()


@pytest.mark.parametrize("args", [["--no-such-flag"], ["--engine", "fast"], ["--robots", "many"]])
def test_usage_errors_exit_2(here: Path, args: list[str]) -> None:
    result = simulate("-s", "small", "-o", "x.mcap", *args)
    assert result.exit_code == 2
    assert not (here / "x.mcap").exists()


def test_an_interrupted_run_keeps_the_old_file_and_a_readable_partial(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    run(RunConfig(scenario=load_scenario("small", {"episodes": 1, "ticks": 10})), out)
    good = out.read_bytes()
    config = RunConfig(scenario=load_scenario("small", {"episodes": 4, "ticks": 30}))
    seen: list[int] = []

    def stop_after_first(episode) -> None:
        seen.append(episode.episode)
        if episode.episode == 1:
            raise KeyboardInterrupt

    with pytest.raises(RunInterrupted) as info:
        run(config, out, progress=stop_after_first)
    (partial,) = tmp_path.glob("run.mcap.*.partial")  # the run's own partial file
    assert seen == [1]
    assert str(info.value).endswith(f"the recording up to there is in {partial}")
    assert out.read_bytes() == good  # untouched
    rec = read_run(partial)
    assert rec.complete  # closed properly, with a summary
    assert rec.episodes == 1 and rec.last_tick == 29
    assert rec.frame("/episodes")["episode"].tolist() == [1]
    # the same first episode as an uninterrupted run
    full = run(config, tmp_path / "full.mcap")
    assert rec.frame("/episodes")["reward"].tolist() == pytest.approx(full.rewards("dp")[:1])
