"""Malformed scenarios, designs and sweeps: an EdlcError or acceptance, never another exception."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from conftest import time_bound

from edlc.testing.fuzz import INPUT_KINDS, exercise_input, mutate_input

ROOT = Path(__file__).resolve().parents[2]
GOOD = {
    "scenario": [
        ROOT / "datasets/scenarios/paper-static.toml",
        ROOT / "datasets/scenarios/catastrophic.toml",
    ],
    "xbt": [ROOT / "edlc/data/xbt/rescue.json", ROOT / "edlc/data/xbt/rescue-q.json"],
    "sweep": [ROOT / "datasets/sweeps/tiny.toml", ROOT / "datasets/sweeps/paper.toml"],
}


def test_malformed_inputs_load_or_fail_cleanly(tmp_path, input_block) -> None:
    outcomes: Counter[tuple[str, str]] = Counter()
    first, count = input_block
    for seed in range(first, first + count):
        rng = np.random.default_rng(seed)
        kind = INPUT_KINDS[seed % len(INPUT_KINDS)]
        good = GOOD[kind][(seed // len(INPUT_KINDS)) % len(GOOD[kind])]
        suffix, data = mutate_input(kind, good, rng)
        path = tmp_path / f"case{suffix}"
        path.write_bytes(data)
        try:
            with time_bound():
                result = exercise_input(kind, path)
        except Exception as exc:
            pytest.fail(f"seed {seed} ({kind} from {good.name}): {type(exc).__name__}: {exc}")
        outcomes[(kind, "accepted" if result == "accepted" else "error")] += 1
    for kind in INPUT_KINDS:
        assert outcomes[(kind, "error")], kind  # the mutations do break inputs
