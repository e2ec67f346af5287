"""``edlc xbt show | check | leaves`` through the real typer app."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.xbt.io import load
from edlc.xbt.render import render_text

ROOT = Path(__file__).resolve().parents[2]
RESCUE = ROOT / "edlc" / "data" / "xbt" / "rescue.json"
DATA = Path(__file__).resolve().parent / "data"

runner = CliRunner()


def run(*args: str):
    return runner.invoke(app, ["xbt", *args])


def test_show_prints_the_fig_1_tree() -> None:
    result = run("show", str(RESCUE))
    assert result.exit_code == 0, result.output
    assert result.stdout == render_text(load(RESCUE))
    assert result.stdout.splitlines()[0].split() == ["choice", "memory=true", "rescue-robot"]
    assert "rescue-robot/explore/move" in result.stdout


@pytest.mark.parametrize(
    ("fmt", "marker"),
    [
        ("ascii", "├── when at_home"),
        ("dot", 'digraph "rescue" {'),
        ("mermaid", "flowchart TD"),
        ("scel", "rescue-robot ≜ home ▷ rescue ▷ return ▷ explore"),
        ("json", '"xbt": 1'),
        ("toml", "[[root.children]]"),
    ],
)
def test_show_each_format(fmt: str, marker: str) -> None:
    result = run("show", str(RESCUE), "--format", fmt)
    assert result.exit_code == 0, result.output
    assert marker in result.stdout


def test_show_json_and_toml_reload_to_the_same_tree() -> None:
    tree = load(RESCUE)
    as_json = run("show", str(RESCUE), "-f", "json").stdout
    assert as_json == RESCUE.read_text()
    as_toml = run("show", str(RESCUE), "-f", "toml").stdout
    assert tomllib.loads(as_toml) == json.loads(as_json)
    assert load(as_toml) == tree


def test_show_plain_no_ids_and_output_file(tmp_path: Path) -> None:
    result = run("show", str(RESCUE), "--plain", "--no-ids")
    assert result.exit_code == 0
    assert result.stdout.isascii()
    assert result.stdout.startswith('choice memory=true "rescue-robot"\n|-- when at_home "home"\n')
    scel = run("show", str(RESCUE), "-f", "scel", "--plain").stdout
    assert scel.startswith("rescue-robot := home |> rescue |> return |> explore\n")
    target = tmp_path / "rescue.toml"
    result = run("show", str(RESCUE), "-f", "toml", "-o", str(target))
    assert result.exit_code == 0 and result.stdout == ""
    assert load(target) == load(RESCUE)


@pytest.mark.parametrize("name", ["rescue.json", "rescue.toml", "rescue-q.json"])
def test_check_ok(name: str) -> None:
    folder = ("datasets" if name.endswith(".toml") else "edlc/data") + "/xbt"
    path = ROOT / folder / name
    result = run("check", str(path), "--world", "graph")
    assert result.exit_code == 0, result.output
    assert result.stdout == f"ok: {path}: 17 nodes, 7 leaves\n"
    assert result.stderr == ""


def test_check_without_world_checks_structure_only() -> None:
    path = DATA / "unknown_leaf.json"
    result = run("check", str(path))
    assert result.exit_code == 0
    assert result.stdout == f"ok: {path}: 7 nodes, 3 leaves\n"
    assert "leaf names not checked" in result.stderr


def test_check_unknown_leaf_is_one_error_line_with_the_node_path() -> None:
    path = DATA / "unknown_leaf.json"
    result = run("check", str(path), "--world", "graph")
    assert result.exit_code == 1
    assert result.stdout == ""
    assert result.stderr == (
        f"error: {path}: robot/explore/move/0: unknown action 'gogo' (known: drop_off, go,"
        " go_learn, home_visit, pick_up, target_home, target_victim)\n"
    )


@pytest.mark.parametrize(
    ("name", "node_path"),
    [
        ("unknown_type.json", "bad/2/move: unknown node type 'externl_choice'"),
        ("missing_children.json", "bad/2/move: sequence: missing field 'children'"),
        ("wrong_times.json", "bad/2/move: times: expected a positive integer, got 'x'"),
        ("bad_policy.toml", "both: policy: expected 'all', 'any' or 'success_on_one'"),
        ("bad_syntax.toml", "line 5, column 8: invalid TOML"),
    ],
)
@pytest.mark.parametrize("command", ["check", "show"])
def test_malformed_files_exit_1_with_one_line(command: str, name: str, node_path: str) -> None:
    path = DATA / name
    result = run(command, str(path))
    assert result.exit_code == 1
    lines = result.stderr.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"error: {path}: {node_path}")
    assert "Traceback" not in result.output


def test_missing_file_and_unknown_world_exit_1(tmp_path: Path) -> None:
    result = run("check", str(tmp_path / "nope.json"))
    assert result.exit_code == 1
    assert result.stderr.startswith("error: ") and "nope.json" in result.stderr
    result = run("check", str(RESCUE), "--world", "moon")
    assert result.exit_code == 1
    assert result.stderr == "error: unknown world 'moon' (known: graph)\n"


@pytest.mark.parametrize(
    "args",
    [
        ("show", str(RESCUE), "--bogus"),
        ("check", str(RESCUE), "--colour"),
        ("show", str(RESCUE), "--format", "png"),
        ("show",),
    ],
)
def test_usage_errors_exit_2(args: tuple[str, ...]) -> None:
    assert run(*args).exit_code == 2


def test_leaves_lists_the_rescue_names() -> None:
    result = run("leaves", "--world", "graph")
    assert result.exit_code == 0
    names = {line.split()[1] for line in result.stdout.splitlines()}
    assert {"go", "candidate_edges", "current_node", "at_home", "drop_off"} <= names


def test_help_has_examples() -> None:
    for args in (["--help"], ["show", "--help"], ["check", "--help"]):
        result = run(*args)
        assert result.exit_code == 0
        assert "edlc xbt" in result.stdout and "Examples" in result.stdout


@pytest.mark.parametrize("name", ["rescue", "rescue-q"])
def test_bundled_designs_are_taken_by_name(name):
    result = runner.invoke(app, ["xbt", "check", name, "--world", "graph"])
    assert result.exit_code == 0, result.output
    assert f"ok: {name}" in result.output
