"""Bad inputs found by trying edlc as a hostile user would: one line, non-zero exit, nothing lost.

Each case was a traceback, a wrong exit code or a silent acceptance before (issue 17's list).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.cli.common import json_text

runner = CliRunner()
FIXTURES = Path(__file__).resolve().parent.parent / "datasets" / "fixtures"


def one_line_error(args: list[str], *words: str) -> None:
    result = runner.invoke(app, args)
    assert result.exit_code == 1, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    for word in words:
        assert word in lines[0], (word, lines[0])


def test_an_output_that_is_a_directory_fails_before_the_run(here: Path) -> None:
    (here / "out").mkdir()
    one_line_error(["simulate", "-s", "small", "-o", "out/", "-q"], "out", "is a directory")
    assert list((here / "out").iterdir()) == []
    assert not list(here.glob("*.partial"))


def test_an_empty_output_path_and_a_file_as_parent_are_one_line_errors(here: Path) -> None:
    one_line_error(["simulate", "-s", "small", "-o", "", "-q"], "empty path")
    (here / "plain").write_text("x")
    one_line_error(["simulate", "-s", "small", "-o", "plain/x.mcap", "-q"], "plain is a file")
    assert (here / "plain").read_text() == "x"


@pytest.mark.parametrize("command", [["info"], ["replay", "--verify"], ["recover", "-o", "r.mcap"]])
@pytest.mark.parametrize("content", [b"", b"\x89MC"])
def test_an_empty_or_cut_file_is_no_run(here: Path, command: list[str], content: bytes) -> None:
    (here / "e.mcap").write_bytes(content)
    one_line_error([command[0], "e.mcap", *command[1:]], "e.mcap", "not an MCAP file")
    assert not (here / "r.mcap").exists()


@pytest.mark.parametrize("command", [["info"], ["recover", "-o", "r.mcap"]])
def test_a_device_is_no_run(here: Path, command: list[str]) -> None:
    one_line_error([command[0], "/dev/null", *command[1:]], "/dev/null", "not a regular file")


def test_a_device_or_an_empty_file_is_no_scenario(here: Path) -> None:
    one_line_error(["simulate", "-s", "/dev/null", "-q", "-o", "x.mcap"], "not a regular file")
    (here / "empty.toml").write_text("# nothing here\n")
    one_line_error(["simulate", "-s", "empty.toml", "-q", "-o", "x.mcap"], "empty scenario file")
    assert not (here / "x.mcap").exists()


def test_an_unknown_fixture_name_is_an_error(here: Path) -> None:
    one_line_error(
        ["fixtures", "check", "nosuch", "--folder", str(FIXTURES)], "'nosuch'", "known: static"
    )


def test_a_registry_path_that_is_a_file_is_an_error(here: Path) -> None:
    (here / "reg").write_text("not a folder")
    one_line_error(["registry", "list", "--registry", "reg"], "reg", "not a registry folder")


def test_json_output_is_strict_json() -> None:
    text = json_text({"ratio": math.inf, "nan": math.nan, "list": [1.0, -math.inf], "ok": 2.5})
    assert json.loads(text, parse_constant=pytest.fail) == {
        "ratio": None,
        "nan": None,
        "list": [1.0, None],
        "ok": 2.5,
    }


@pytest.mark.parametrize(
    ("line", "words"),
    [
        ('robots = "3"', ["robots", "must be an integer"]),
        ("robots = true", ["robots", "must be an integer"]),
        ("dt = inf", ["dt", "must be finite"]),
        ("failure_penalty = nan", ["failure_penalty", "must be finite"]),
        ("[victims]\npickup_reward = -inf", ["victims.pickup_reward", "must be finite"]),
    ],
)
def test_scenarios_are_strict_and_finite(here: Path, line: str, words: list[str]) -> None:
    (here / "bad.toml").write_text(f'base = "small"\n{line}\n')
    one_line_error(["simulate", "-s", "bad.toml", "-q", "-o", "x.mcap"], "bad.toml", *words)
    assert not (here / "x.mcap").exists()


def test_sweep_specs_are_strict(here: Path) -> None:
    (here / "s.toml").write_text('output = "out"\nmix = "yes"\n[grid]\nseed = [0]\n')
    one_line_error(["sweep", "s.toml", "--dry-run"], "s.toml", "mix")


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        (b"dt_ns\n\x00\x00\x001000000000", b"dt_ns\n\x00\x00\x00         0", ["dt_ns", "0"]),
        (b"dt_ns\n\x00\x00\x001000000000", b"dt_ns\n\x00\x00\x0010000000:0", ["dt_ns"]),
        (b"seed\x01\x00\x00\x003", b"seed\x01\x00\x00\x00x", ["seed"]),
    ],
)
@pytest.mark.parametrize("command", [["info"], ["replay", "--verify"]])
def test_damaged_run_metadata_is_named(here: Path, old, new, words, command) -> None:
    """No CRC covers metadata: a flipped byte there must not reach int() unchecked."""
    data = (FIXTURES / "static.mcap").read_bytes()
    assert data.count(old) == 1 and len(old) == len(new)
    (here / "bad.mcap").write_bytes(data.replace(old, new))
    one_line_error([command[0], "bad.mcap", *command[1:]], "bad.mcap", "edlc.run metadata", *words)


@pytest.mark.parametrize(
    ("flag", "value", "bound"),
    [
        ("--nodes", "10000000000000", "nodes: must be <= 1000000"),
        ("--nodes", "30000", "nodes: must be <= 20000 without graph.degree"),
        ("--robots", "10000000000000", "robots: must be <= 1000000"),
        ("--robots", str(2**63), "robots: must be <= 1000000"),
        ("--ticks", "1000000000000", "ticks: must be <= 1000000"),
        ("--episodes", str(2**64), "episodes: must be <= 100000"),
    ],
)
def test_sizes_have_upper_bounds(here: Path, flag: str, value: str, bound: str) -> None:
    one_line_error(["simulate", "-s", "small", flag, value, "-q", "-o", "x.mcap"], bound)
    assert not (here / "x.mcap").exists()


def negate_chain(depth: int) -> dict:
    node: dict = {"type": "action", "leaf": "target_home"}
    for _ in range(depth):
        node = {"type": "negate", "child": node}
    return {"xbt": 1, "root": node}


@pytest.mark.parametrize("command", ["check", "show"])
def test_a_tree_nested_too_deep_is_refused_by_the_loader(here: Path, command: str) -> None:
    (here / "deep.json").write_text(json.dumps(negate_chain(490)))
    one_line_error(["xbt", command, "deep.json"], "deep.json", "492 levels deep", "at most 100")
    (here / "deep.toml").write_text("a = " + "[" * 10_000 + "]" * 10_000 + "\n")
    one_line_error(["xbt", command, "deep.toml"], "deep.toml", "nested too deeply")


@pytest.mark.parametrize("engine", ["reference", "batched"])
def test_the_deepest_accepted_tree_runs_on_both_engines(here: Path, engine: str) -> None:
    (here / "deep.json").write_text(json.dumps(negate_chain(98)))  # 100 levels
    args = ["-s", "small", "--episodes", "1", "--ticks", "3", "--robots", "2", "-q"]
    result = runner.invoke(
        app, ["simulate", *args, "--design", "deep.json", "--engine", engine, "-o", "d.mcap"]
    )
    assert result.exit_code == 0, result.output
    assert (here / "d.mcap").is_file()


def test_a_leaf_called_without_the_candidate_it_needs_is_caught_before_the_run(here: Path) -> None:
    tree = {
        "xbt": 1,
        "root": {
            "type": "sequence",
            "children": [
                {"type": "action", "leaf": "target_home"},
                {"type": "action", "leaf": "go"},  # go(dst) outside an external choice
            ],
        },
    }
    (here / "go.json").write_text(json.dumps(tree))
    expected = ["root/1", "action 'go' takes a candidate", "external_choice"]
    result = runner.invoke(app, ["xbt", "check", "go.json", "--world", "graph"])
    assert result.exit_code == 1 and "action 'go' takes a candidate" in result.output
    one_line_error(
        ["simulate", "-s", "small", "--episodes", "1", "--design", "go.json", "-q", "-o", "g.mcap"],
        "design:",
        *expected,
    )
    assert not (here / "g.mcap").exists()


def test_a_base_chain_is_bounded(here: Path) -> None:
    for i in range(1500):
        base = f"c{i + 1}.toml" if i < 1499 else "small"
        (here / f"c{i}.toml").write_text(f'base = "{base}"\n')
    one_line_error(["simulate", "-s", "c0.toml", "-q", "-o", "x.mcap"], "base chain longer than")
    (here / "c30.toml").write_text('base = "small"\n')  # 31 files: within the bound
    result = runner.invoke(
        app, ["simulate", "-s", "c0.toml", "--episodes", "1", "-q", "-o", "x.mcap"]
    )
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize(
    ("table", "words"),
    [
        ("robots = 3", ["unknown key 'robots'"]),
        ('teachers = ["dp"]', ["scenario is required"]),
        ('scenario = "small"\nteachers = "dp"', ["teachers must be a non-empty array"]),
        ('scenario = "small"\nteachers = ["dp"]\nmix = "yes"', ["mix must be true or false"]),
    ],
)
def test_a_malformed_fixtures_file_is_one_line(here: Path, table: str, words: list[str]) -> None:
    (here / "fx").mkdir()
    (here / "fx" / "fixtures.toml").write_text(f"[static]\n{table}\n")
    for command in ("check", "update"):
        one_line_error(["fixtures", command, "--folder", "fx"], "fixtures.toml", "[static]", *words)
