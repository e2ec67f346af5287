"""``edlc sweep`` through the real app (CliRunner): dry run, errors, a run, JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "datasets" / "sweeps" / "tiny.toml"
NAMES = [
    "small__teacher-oracle__seed-0",
    "small__teacher-dp__seed-0",
    "small__teacher-oracle__seed-1",
    "small__teacher-dp__seed-1",
]


def edlc(*args: str):
    return CliRunner().invoke(app, ["sweep", *args])


def error_line(result) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    return lines[0]


def test_dry_run_lists_the_points_and_runs_nothing(tmp_path):
    out = tmp_path / "out"
    result = edlc(str(TINY), "--dry-run", "-o", str(out))
    assert result.exit_code == 0, result.output
    for i, name in enumerate(NAMES, 1):
        assert f"  {i}  pending  {name}\n" in result.stdout
    assert "would run 4 of 4 points" in result.stdout
    assert not out.exists()
    listed = edlc(str(TINY), "--dry-run", "--json", "-o", str(out), "--limit", "3")
    data = json.loads(listed.stdout)
    assert [p["name"] for p in data["points"]] == NAMES
    assert {p["state"] for p in data["points"]} == {"pending"}
    assert data["would_run"] == NAMES[:3]
    assert data["output"] == str(out)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('output = "o"\n[grid]\nseed = "zero"\n', "error: spec.toml: grid.seed: must be a list"),
        ('output = "o"\n[grid]\nrobot = [1]\n', "error: spec.toml: grid.robot: 'robot' is not"),
        ("not toml at all = = \n", "error: spec.toml: invalid TOML"),
    ],
)
def test_bad_spec_is_one_line_exit_1(tmp_path, text, expected):
    path = tmp_path / "spec.toml"
    path.write_text(text)
    result = edlc(str(path), "--dry-run")
    assert result.exit_code == 1
    assert error_line(result).startswith(expected)


def test_missing_spec_is_one_line_exit_1(tmp_path):
    result = edlc(str(tmp_path / "nope.toml"))
    assert result.exit_code == 1
    assert "no such sweep spec" in error_line(result)


@pytest.mark.parametrize(
    "args",
    [
        ["--scheduler", "tcp://127.0.0.1:1", "--dask-local", "2"],
        ["--workers", "2", "--dask-local", "2"],
        ["--transfer"],
        ["--limit", "-1"],
    ],
)
def test_conflicting_options_are_usage_errors(args):
    result = edlc(str(TINY), *args)
    assert result.exit_code == 2, result.output


def test_unreachable_scheduler_is_one_line_exit_1(tmp_path):
    result = edlc(
        str(TINY),
        "-o",
        str(tmp_path / "o"),
        "--scheduler",
        "tcp://127.0.0.1:9",
        "--connect-timeout",
        "1",
    )
    assert result.exit_code == 1
    assert "cannot connect to the Dask scheduler at tcp://127.0.0.1:9" in error_line(result)


def test_run_prints_json_and_resumes(tmp_path):
    out = tmp_path / "out"
    first = edlc(str(TINY), "-o", str(out), "--workers", "0", "--limit", "1", "--json")
    assert first.exit_code == 0, first.output
    data = json.loads(first.stdout)
    assert data["points"] == {"ok": 1, "pending": 3}
    assert set(data["files"]) == {"results.parquet", "results.csv", "summary.csv", "reward.png"}
    assert data["summary"][0]["teacher"] == "oracle"
    second = edlc(str(TINY), "-o", str(out), "--workers", "0")
    assert second.exit_code == 0, second.output
    assert "skipped 1" in second.stdout and "ok 3" in second.stdout
    assert "per configuration across seeds" in second.stdout


def test_failed_point_exits_1_after_the_others_ran(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text(  # ghost@1 is in no registry: that point fails while running
        'output = "out"\n[grid]\nscenario = ["small"]\nteacher = ["dp", "ghost@1"]\n'
        "[overrides]\nepisodes = 1\nticks = 10\nrobots = 3\n"
    )
    result = edlc(str(path), "--workers", "0", "--json")
    assert result.exit_code == 1
    assert error_line(result) == (
        f"error: 1 of 2 points failed (see {tmp_path / 'out'}/*.error.txt)"
    )
    data = json.loads(result.stdout)
    assert data["points"] == {"ok": 1, "failed": 1}
    assert list(data["failed"]) == ["small__teacher-ghost=1"]
    assert "ghost" in data["failed"]["small__teacher-ghost=1"]
