"""One vocabulary across commands (issue 18): --set and the shared scenario options, edlc scenario,
sweeps checked before they run, typed choices and grouped help."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.record import read_run

runner = CliRunner()
ROOT = Path(__file__).resolve().parent.parent
TINY = ["--robots", "4", "--nodes", "30", "--ticks", "20"]


def ok(args: list[str]) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == 0, (args, result.output)
    return result.output


def one_line_error(args: list[str], *words: str) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == 1, (args, result.output)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


def damage_episodes(path: Path) -> list[int]:
    events = read_run(path).frame("/world/events")
    return sorted(events.loc[events["kind"] != "initial", "episode"].tolist())


def test_simulate_takes_set_for_any_scenario_key(here: Path) -> None:
    ok(["simulate", "-s", "paper-catastrophic", "--episodes", "6", *TINY, "-q", "-o", "a.mcap",
        "--set", "damage.0.after_episode=3", "--set", "victims.dropoff_reward=5000"])  # fmt: skip
    run = read_run(here / "a.mcap")
    assert damage_episodes(here / "a.mcap") == [4]  # after episode 3, not 25
    assert run.config["scenario"]["victims"]["dropoff_reward"] == 5000.0
    assert run.config["scenario"]["episodes"] == 6


@pytest.mark.parametrize(
    ("sets", "words"),
    [
        (["episodes"], ["--set episodes", "KEY=VALUE"]),
        (["=3"], ["--set =3", "KEY=VALUE"]),
        (["nosuch=1"], ["--set nosuch=1", "unknown field"]),
        (["victims.locate_p=2"], ["--set victims.locate_p=2", "must be <= 1"]),
        (['robots="3"'], ['--set robots="3"', "must be an integer"]),
        (["damage.4.p_add=0.1"], ["--set damage.4.p_add=0.1", "no element damage.4"]),
        (["victims.pickup_reward=nan"], ["pickup_reward", "finite"]),
    ],
)
def test_a_bad_set_is_one_line_naming_it(here: Path, sets: list[str], words: list[str]) -> None:
    args = [w for s in sets for w in ("--set", s)]
    one_line_error(["simulate", "-s", "paper-catastrophic", *args, "-q", "-o", "x.mcap"], *words)
    assert not (here / "x.mcap").exists()


def test_cycle_takes_the_same_options(here: Path) -> None:
    ok(["cycle", "-s", "paper-catastrophic", "--episodes", "4", *TINY, "--iterations", "1",
        "--set", "damage.0.after_episode=2", "--registry", "reg", "-o", "cyc", "-q"])  # fmt: skip
    runs = sorted((here / "cyc").glob("*.mcap"))
    assert runs and damage_episodes(runs[0]) == [3]
    one_line_error(["cycle", "-s", "small", "--set", "ticks=0", "--registry", "reg", "-q"],
                   "--set ticks=0", "ticks")  # fmt: skip


def test_a_sweep_takes_set_as_a_base_for_every_point(here: Path) -> None:
    spec = ROOT / "datasets" / "sweeps" / "tiny.toml"
    ok(["sweep", str(spec), "-o", "sw", "--workers", "1", "-q", "--set", "episodes=1",
        "--set", "victims.locate_p=0.9"])  # fmt: skip
    runs = sorted((here / "sw").glob("*.mcap"))
    assert len(runs) == 4
    for path in runs:
        scenario = read_run(path).config["scenario"]
        assert scenario["episodes"] == 1 and scenario["victims"]["locate_p"] == 0.9
        assert scenario["robots"] == 3  # the spec's own [overrides] still apply


def test_a_sweep_with_an_invalid_point_fails_before_anything_runs(here: Path) -> None:
    (here / "bad.toml").write_text(
        'description = "one bad value"\noutput = "out"\n[grid]\nscenario = ["small"]\n'
        'seed = [0, 1]\n"victims.locate_p" = [0.5, 2.0]\n[overrides]\nepisodes = 1\n'
    )
    for extra in (["--dry-run"], ["--workers", "1"]):
        one_line_error(["sweep", "bad.toml", *extra], "2 of 4 points are invalid",
                       "nothing was run", "victims.locate_p")  # fmt: skip
        assert not (here / "out").exists()


def test_scenario_show_writes_a_file_that_runs_the_same_bytes(here: Path) -> None:
    text = ok(["scenario", "show", "paper-gradual", "--set", "episodes=2", *TINY])
    (here / "s.toml").write_text(text)
    ok(["simulate", "-s", "s.toml", "-q", "-o", "from-file.mcap"])
    ok(["simulate", "-s", "paper-gradual", "--episodes", "2", *TINY, "-q", "-o", "direct.mcap"])
    assert (here / "from-file.mcap").read_bytes() == (here / "direct.mcap").read_bytes()
    assert '"name": "paper-gradual"' in ok(["scenario", "show", "paper-gradual", "-f", "json"])


def test_scenario_list_and_check(here: Path) -> None:
    listed = ok(["scenario", "list"])
    for name in ("paper-static", "paper-catastrophic", "paper-gradual", "small"):
        assert name in listed
    (here / "good.toml").write_text('base = "small"\nrobots = 7\n')
    assert ok(["scenario", "check", "good.toml"]).startswith("ok: good: 30 nodes, 7 robots")
    (here / "bad.toml").write_text('base = "small"\nrobots = -7\n')
    one_line_error(["scenario", "check", "bad.toml"], "bad.toml", "robots", "must be > 0")


def test_help_groups_options_and_lists_choices() -> None:
    text = runner.invoke(app, ["simulate", "--help"], env={"COLUMNS": "200"}).output
    for panel in ("Scenario", "Teachers and design", "Physics world", "Output"):
        assert f"─ {panel} " in text, panel
    assert "auto|compiled|batched|reference" in text
    assert "graph|physics" in text
    result = runner.invoke(app, ["simulate", "--engine", "fast", "-q"])
    assert result.exit_code == 2 and "fast" in result.output  # typer rejects it itself
