"""Shared data of the feedback tests: the stored fixture run and one report made once."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app

FIXTURE_DIR = Path(__file__).resolve().parents[2] / "datasets" / "fixtures" / "report"
FIXTURE = FIXTURE_DIR / "run.mcap"


@pytest.fixture(scope="session")
def separate_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh run with one swarm per teacher (the fixture has one mixed swarm)."""
    path = tmp_path_factory.mktemp("sim") / "separate.mcap"
    r = CliRunner().invoke(
        app,
        [
            "simulate",
            "-q",
            "-s",
            "small",
            "-t",
            "oracle,dp",
            "--episodes",
            "3",
            "--ticks",
            "30",
            "-o",
            str(path),
        ],
    )
    assert r.exit_code == 0, r.output
    return path


@pytest.fixture(scope="session")
def report(tmp_path_factory: pytest.TempPathFactory, separate_run: Path) -> tuple[Path, object]:
    """``edlc report FIXTURE SEPARATE --out DIR`` (with plots), run once: (DIR, result)."""
    out = tmp_path_factory.mktemp("report")
    result = CliRunner().invoke(app, ["report", str(FIXTURE), str(separate_run), "--out", str(out)])
    return out, result
