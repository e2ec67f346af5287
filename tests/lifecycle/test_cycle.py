"""The EDLC cycle (``edlc cycle``): deploy, simulate, report, retrain, gate; with a ledger."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.lifecycle.registry import Registry
from edlc.record import read_run


def strict_json(text: str):
    """Parse JSON refusing the non-standard Infinity/NaN constants."""

    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def cycle(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cycle")
    reg, out = tmp / "registry", tmp / "runs"
    res = CliRunner().invoke(
        app,
        ["cycle", "-s", "small", "--iterations", "2", "--registry", str(reg), "--out", str(out)],
    )
    assert res.exit_code == 0, res.output
    return res, Registry(reg), out, strict_json((out / "ledger.json").read_text())


def test_ledger_has_two_iterations_with_increasing_versions(cycle):
    res, _, out, ledger = cycle
    assert [e["iteration"] for e in ledger] == [1, 2]
    assert [e["deployed"] for e in ledger] == ["dp@1", "dp@2"]
    assert [e["candidate"] for e in ledger] == ["dp@2", "dp@3"]
    assert [e["decision"] for e in ledger] == ["promoted", "promoted"]  # no gate: always
    for e in ledger:
        assert Path(e["run"]).is_file() and Path(e["run"]).parent == out
        assert e["eval_deployed"] is None and e["eval_candidate"] is None
        assert e["retrain"]["samples"] > 0
    assert "EDLC cycle on small" in res.output


def test_every_iteration_runs_the_deployed_version_on_the_same_world(cycle):
    _, _, _, ledger = cycle
    configs = [read_run(e["run"], topics=[]).info for e in ledger]
    assert [c.config["teachers"] for c in configs] == [["dp@1"], ["dp@2"]]
    assert [c.teacher_versions["dp"] for c in configs] == ["dp@1", "dp@2"]
    scenarios = [c.config["scenario"] for c in configs]
    assert scenarios[0]["world_seed"] == scenarios[1]["world_seed"]
    assert scenarios[1]["seed"] == scenarios[0]["seed"] + 1


def test_registry_lineage_and_aliases_follow_the_ledger(cycle):
    _, reg, _, ledger = cycle
    assert reg.version_numbers("dp") == [1, 2, 3]
    chain = reg.lineage("dp", 3)
    assert [v.version for v in chain] == [1, 2, 3]
    assert chain[0].trainer["method"] == "initial" and not chain[0].runs
    for version, entry in zip(chain[1:], ledger, strict=True):
        (ref,) = version.runs
        assert ref.path == entry["run"]
        assert ref.sha256 == hashlib.sha256(Path(entry["run"]).read_bytes()).hexdigest()
        assert version.trainer["from"] == entry["deployed"]
    aliases = reg.aliases("dp")
    assert aliases["deployed"] == 3 and aliases["candidate"] == 3
    moves = reg.history("dp", "deployed")
    assert [m["to"] for m in moves] == [1, 2, 3], moves  # v1, then each promotion


def test_second_iteration_starts_no_worse(cycle):
    """Observed on small: about -30k early reward with v1 (epsilon ~1), +144k with v2."""
    _, _, _, ledger = cycle
    assert ledger[1]["reward_early"] >= ledger[0]["reward_early"]
    assert ledger[1]["retrain"]["wrong_edges_before"] == ledger[0]["retrain"]["wrong_edges_after"]


def test_gate_promotes_only_a_candidate_that_is_no_worse(tmp_path):
    reg, out = tmp_path / "registry", tmp_path / "runs"
    res = CliRunner().invoke(
        app,
        [
            "cycle",
            "-s",
            "small",
            "--iterations",
            "1",
            "--episodes",
            "3",
            "--gate",
            "heldout",
            "--eval-episodes",
            "1",
            "--registry",
            str(reg),
            "--out",
            str(out),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    (entry,) = strict_json((out / "ledger.json").read_text())
    assert entry["eval_deployed"] is not None and entry["eval_candidate"] is not None
    promoted = entry["eval_candidate"] >= entry["eval_deployed"]
    assert entry["decision"] == ("promoted" if promoted else "rejected")
    assert Registry(reg).aliases("dp")["deployed"] == (2 if promoted else 1)
    assert Registry(reg).aliases("dp")["candidate"] == 2


def test_the_fork_gate_judges_the_candidate_at_the_runs_worst_moment(tmp_path):
    from edlc.lifecycle.cycle import worst_moment
    from edlc.record import read_run

    assert worst_moment([5.0, 9.0, 2.0, 3.0]) == 3  # after the drop from 9 to 2
    assert worst_moment([1.0, 2.0, 3.0]) == 2  # no drop: the lowest after the first
    assert worst_moment([4.0]) == 1
    reg, out = tmp_path / "registry", tmp_path / "runs"
    res = CliRunner().invoke(
        app,
        ["cycle", "-s", "paper-catastrophic", "--episodes", "4", "--robots", "4", "--nodes",
         "30", "--ticks", "25", "--set", "damage.0.after_episode=2", "--iterations", "1",
         "--gate", "fork", "--eval-episodes", "1", "--registry", str(reg), "--out", str(out)],
        env={"COLUMNS": "200"},
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "fork deployed" in res.output and "fork candidate" in res.output
    (entry,) = strict_json((out / "ledger.json").read_text())
    assert entry["eval_deployed"] is not None  # both numbers: held out and forked
    assert entry["fork_episode"] >= 2 and entry["fork_candidate"] is not None
    promoted = entry["fork_candidate"] >= entry["fork_deployed"]
    assert entry["decision"] == ("promoted" if promoted else "rejected")
    forked = read_run(entry["fork_run"])
    lineage = forked.info.extra["fork"]
    assert lineage["chain"][0]["tick"] == (entry["fork_episode"] - 1) * 25
    assert lineage["chain"][0]["changes"]["teachers"] == [entry["candidate"]]
