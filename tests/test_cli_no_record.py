"""``edlc simulate --no-record``: the run and its episode table, no file, nothing encoded."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

import edlc.experiment.recording
import edlc.record
from edlc.cli.app import app

runner = CliRunner()

SMALL = ("-s", "small", "--set", "episodes=2", "--seed", "4")


def simulate(*args: str):
    return runner.invoke(app, ["simulate", *args])


def table(stdout: str) -> list[str]:
    """The episode table and the sparklines: every line before the closing figures."""
    lines = stdout.splitlines()
    end = next(i for i, line in enumerate(lines) if line.startswith(("recorded ", "ran ")))
    return lines[:end]


def test_the_table_is_the_recorded_runs_and_no_file_is_written(here: Path) -> None:
    recorded = simulate(*SMALL, "-o", "r.mcap")
    assert recorded.exit_code == 0, recorded.output
    (here / "r.mcap").unlink()
    plain = simulate(*SMALL, "--no-record")
    assert plain.exit_code == 0, plain.output
    assert "total reward per episode" in plain.stdout
    assert table(plain.stdout) == table(recorded.stdout)
    closing = " ".join(plain.stdout.splitlines()[len(table(plain.stdout)) :])
    assert closing.startswith("ran 100 ticks x 5 robots in ") and closing.endswith(", not recorded")
    assert "next:" not in plain.stdout and ".mcap" not in plain.stdout
    assert list(here.iterdir()) == []  # no runs/, no partial, no lock


def test_nothing_is_encoded(here: Path, monkeypatch) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError("a recorder was made for a --no-record run")

    monkeypatch.setattr(edlc.record, "Recorder", refuse)
    monkeypatch.setattr(edlc.experiment.recording.RunRecorder, "__init__", refuse)
    result = simulate(*SMALL, "--no-record", "-q")
    assert result.exit_code == 0, result.output
    assert result.stdout == "" and result.stderr == ""
    assert list(here.iterdir()) == []


def test_json_has_no_path_and_the_recorded_rewards(here: Path) -> None:
    recorded = simulate(*SMALL, "-t", "oracle,dp", "-o", "r.mcap", "--json")
    plain = simulate(*SMALL, "-t", "oracle,dp", "--no-record", "--json")
    assert recorded.exit_code == 0 and plain.exit_code == 0, plain.output
    a, b = (json.loads(r.stdout.strip().splitlines()[-1]) for r in (recorded, plain))
    assert a["path"] == "r.mcap" and b["path"] is None
    assert b["rewards"] == a["rewards"] and set(b["rewards"]) == {"oracle", "dp"}
    assert b["ticks"] == a["ticks"] == 100 and b["robot_ticks"] == a["robot_ticks"]
    assert [p.name for p in here.iterdir()] == ["r.mcap"]


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["-o", "x.mcap"], "--out"),
        (["--out", "runs/x.mcap"], "--out"),
        (["--trace-xbt"], "--trace-xbt"),
        (["--rerun"], "--rerun"),
        (["--rerun-connect", "rerun+http://127.0.0.1:9/proxy"], "--rerun-connect"),
        (["--rerun-save", "x.rrd"], "--rerun-save"),
    ],
)
def test_an_option_that_needs_the_file_is_a_one_line_usage_error(
    here: Path, args: list[str], option: str
) -> None:
    result = simulate(*SMALL, "--no-record", *args)
    assert result.exit_code == 2
    assert result.stderr.splitlines() == [
        f"error: {option} needs the recording: it cannot be combined with --no-record"
    ]
    assert result.stdout == ""
    assert list(here.iterdir()) == []


def test_the_option_is_in_the_output_panel() -> None:
    text = runner.invoke(app, ["simulate", "--help"], env={"COLUMNS": "200"}).output
    panel = text[text.index("─ Output ") :]
    assert "--no-record" in panel
