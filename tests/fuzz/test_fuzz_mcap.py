"""Damaged recordings: an EdlcError or a result, never another exception, never a hang.

Each case is a seed: the mutation (:func:`edlc.testing.fuzz.mutate_mcap`) of a stored fixture is
drawn from it, so a failure prints the seed that reproduces it. The quick profile runs a few
hundred cases; ``--fuzz-long`` runs 10,000.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from conftest import time_bound
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.testing.fuzz import MCAP_MUTATIONS, exercise_run, mutate_mcap

FIXTURES = Path(__file__).resolve().parents[2] / "datasets" / "fixtures"
SMALL = ["static.mcap", "traced.mcap", "physics.mcap", "catastrophic.mcap", "multi-teacher.mcap"]


def _cases(n: int, offset: int = 0):
    for seed in range(offset, offset + n):
        rng = np.random.default_rng(seed)
        name = SMALL[seed % len(SMALL)]
        kind, data = mutate_mcap((FIXTURES / name).read_bytes(), rng)
        yield seed, name, kind, data


def test_damaged_recordings_read_or_fail_cleanly(tmp_path, mcap_block) -> None:
    outcomes: Counter[str] = Counter()
    kinds: Counter[str] = Counter()
    path = tmp_path / "case.mcap"
    first, count = mcap_block
    for seed, name, kind, data in _cases(count, first):
        path.write_bytes(data)
        kinds[kind] += 1
        try:
            with time_bound():
                result = exercise_run(path)
        except Exception as exc:  # a crash or a hang: the seed reproduces it
            pytest.fail(f"seed {seed} ({kind} of {name}): {type(exc).__name__}: {exc}")
        outcomes["read" if result == "read" else "error"] += 1
    if count >= 100:
        assert set(kinds) == set(MCAP_MUTATIONS)  # every kind of damage was tried
        assert outcomes["read"] and outcomes["error"]  # some files stay readable, some do not


def test_damaged_recordings_through_the_cli(tmp_path, cli_block) -> None:
    runner = CliRunner()
    path = tmp_path / "case.mcap"
    first, count = cli_block
    for seed, name, kind, data in _cases(count, offset=100_000 + first):
        path.write_bytes(data)
        out = tmp_path / f"recovered-{seed}.mcap"
        for args in (["info", str(path)], ["recover", str(path), "-o", str(out)]):
            with time_bound(60):
                result = runner.invoke(app, args)
            where = f"seed {seed} ({kind} of {name}): edlc {' '.join(args[:1])}"
            assert result.exception is None or isinstance(result.exception, SystemExit), (
                where,
                result.exception,
            )
            assert result.exit_code in (0, 1, 2), (where, result.output)
            assert "Traceback" not in result.output, (where, result.output)
            if result.exit_code:
                lines = result.output.strip().splitlines()
                assert lines and lines[-1].startswith("error:"), (where, result.output)
            if args[0] == "recover" and result.exit_code == 0:
                assert exercise_run(out) == "read", where  # recover writes only readable files
