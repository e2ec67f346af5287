"""Bad inputs, second round (issue 26): one ``error:`` line and exit 1, never a traceback.

Each case was a traceback or a silent acceptance before: scenario files nested 10,000 deep, a
``dt`` whose tick times overflow, strings for the physics world's integers, an empty teacher name
for ``retrain``, and sweeps of more points than anyone can run.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app

runner = CliRunner()


def assert_one_line_error(args: list[str], *words: str, code: int = 1) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == code, result.output
    lines = result.stderr.splitlines()
    if code == 1:
        assert len(lines) == 1 and lines[0].startswith("error: "), lines
    text = " ".join(lines)
    for word in words:
        assert word in text, (word, text)
    return text


def assert_refused(here: Path, text: str, *words: str) -> None:
    (here / "bad.toml").write_text(text)
    assert_one_line_error(["simulate", "-s", "bad.toml", "-q", "-o", "x.mcap"], "bad.toml", *words)
    assert not (here / "x.mcap").exists()
    assert not list(here.glob("*.partial"))


# ---------------------------------------------------------------------------- nesting
@pytest.mark.parametrize(
    ("value", "words"),
    [
        ("[" * 10_000 + "]" * 10_000, ["invalid TOML: nested too deeply"]),
        ("{a = " * 5_000 + "1" + "}" * 5_000, ["invalid TOML: nested too deeply"]),
        ("[" * 100 + "]" * 100, ["x: nested more than 32 levels deep"]),
    ],
)
def test_a_scenario_nested_too_deep_is_one_line(here: Path, value: str, words: list[str]) -> None:
    assert_refused(here, f'base = "small"\nx = {value}\n', *words)


def test_a_deep_physics_table_is_refused_before_the_merge(here: Path) -> None:
    deep = "{a = " * 200 + "1" + "}" * 200  # parses, but deeper than any scenario
    assert_refused(here, f'base = "small"\n[physics]\nx = {deep}\n', "physics: nested more than")


def test_a_deep_base_file_is_named(here: Path) -> None:
    (here / "deep.toml").write_text('base = "small"\nx = ' + "[" * 10_000 + "]" * 10_000 + "\n")
    (here / "top.toml").write_text('base = "deep.toml"\n')
    args = ["simulate", "-s", "top.toml", "-q", "-o", "x.mcap"]
    assert_one_line_error(args, "error: deep.toml: invalid TOML: nested too deeply")


@pytest.mark.parametrize("where", ["grid", "overrides"])
def test_a_sweep_nested_too_deep_is_one_line(here: Path, where: str) -> None:
    deep = "[" * 10_000 + "]" * 10_000
    (here / "s.toml").write_text(f'output = "out"\n[{where}]\nseed = {deep}\n')
    assert_one_line_error(["sweep", "s.toml", "--dry-run"], "s.toml", "nested too deeply")
    (here / "s.toml").write_text(f'output = "out"\n[{where}]\nx = {"[" * 100}1{"]" * 100}\n')
    assert_one_line_error(
        ["sweep", "s.toml", "--dry-run"], "s.toml", "nested more than 32 levels deep"
    )


def test_a_design_nested_too_deep_in_a_sweep_is_one_line(here: Path) -> None:
    (here / "d.json").write_text("[" * 100_000 + "]" * 100_000)
    (here / "s.toml").write_text('output = "out"\ndesign = "d.json"\n[grid]\nseed = [0]\n')
    assert_one_line_error(["sweep", "s.toml", "--dry-run"], "s.toml", "design", "nested too deeply")


def test_a_deep_set_value_is_one_line(here: Path) -> None:
    deep = "[" * 10_000 + "]" * 10_000
    assert_one_line_error(
        ["simulate", "-s", "small", "--set", f"physics={deep}", "-q", "-o", "x.mcap"]
    )
    assert_one_line_error(
        [
            "simulate",
            "-s",
            "small",
            "--set",
            f"physics.x={'[' * 50}{']' * 50}",
            "-q",
            "-o",
            "x.mcap",
        ],
        "nested more than 32 levels deep",
    )


# ---------------------------------------------------------------------------- dt
@pytest.mark.parametrize(
    ("line", "words"),
    [
        ("dt = 1e308", ["dt: must be <= 1000000"]),
        ("dt = 1e-12", ["dt: must be >= 1e-09"]),  # 0 ns per tick: every message at time 0
        ("dt = 0.0", ["dt: must be >= 1e-09"]),
        ("dt = 1e5\nepisodes = 100000\nticks = 1000", ["dt: episodes * ticks * dt", "2**63 ns"]),
    ],
)
def test_a_tick_that_overflows_the_clock_is_refused(here: Path, line: str, words: list[str]):
    assert_refused(here, f'base = "small"\n{line}\n', *words)


def test_the_longest_run_that_fits_the_clock_is_accepted() -> None:
    from edlc.sim.scenario import load_scenario

    # 10 x 50 ticks: 500 * dt * 1e9 < 2**63 up to dt = 1.8e7 s; the tick bound (1e6 s) is first
    sc = load_scenario("small", {"dt": 1e6})
    assert sc.dt_ns == 10**15 and sc.total_ticks * sc.dt_ns < 2**63
    sc = load_scenario("small", {"dt": 1e-9})
    assert sc.dt_ns == 1


# ---------------------------------------------------------------------------- physics
@pytest.mark.parametrize(
    ("line", "words"),
    [
        ('substeps = "3"', ["physics.substeps: must be an integer"]),
        ('iterations = "3"', ["physics.iterations: must be an integer"]),
        ('timeout_ticks = "3"', ["physics.timeout_ticks: must be an integer"]),
        ("substeps = 3.0", ["physics.substeps: must be an integer"]),
        ("iterations = true", ["physics.iterations: must be an integer"]),
        ('speed = "fast"', ["physics.speed: must be a number"]),
        ("speed = true", ["physics.speed: must be a number"]),
        ("speed = inf", ["physics.speed: must be finite"]),
        ("robot_radius = nan", ["physics.robot_radius: must be finite"]),
        ("speed = 1e300", ["physics.speed: must be <= 2147483648"]),
        ("dt = 1e-300", ["physics.dt: must be >= 1e-06"]),
        ("timeout_ticks = 10000000000", ["physics.timeout_ticks: must be <= 1000000"]),
        ('collisions = "yes"', ["physics.collisions: must be true or false"]),
        ("warp = 9", ["physics.warp: unknown field"]),
    ],
)
@pytest.mark.parametrize("world", ["graph", "physics"])
def test_the_physics_table_is_strict(here: Path, world: str, line: str, words: list[str]) -> None:
    assert_refused(here, f'base = "small"\nworld = "{world}"\n[physics]\n{line}\n', *words)


def test_every_bad_physics_value_is_named_in_one_line(here: Path) -> None:
    assert_refused(
        here,
        'base = "small"\n[physics]\nsubsteps = "3"\niterations = "3"\n',
        "bad.toml: physics.substeps: must be an integer",
        "bad.toml: physics.iterations: must be an integer",
    )


def test_a_physics_table_of_the_wrong_type_is_one_line(here: Path) -> None:
    assert_refused(here, 'base = "small"\nphysics = 3\n', "physics: must be a table")


# ---------------------------------------------------------------------------- retrain
@pytest.mark.parametrize("name", ["", " ", "dp\n", "1dp", "a/b", "x" * 65, "dp@3"])
def test_retrain_refuses_a_bad_teacher_name(here: Path, name: str) -> None:
    static = Path(__file__).resolve().parent.parent / "datasets" / "fixtures" / "static.mcap"
    args = ["retrain", str(static), "-t", "dp", "--name", name, "--registry", "reg"]
    assert_one_line_error(args, "bad teacher name")
    assert not (here / "reg").exists() or not list((here / "reg").rglob("*.json"))


def test_the_registry_refuses_a_name_with_a_trailing_newline(here: Path) -> None:
    from edlc.lifecycle.registry.model import SpecError, check_alias, check_name, parse_spec

    for check in (check_name, check_alias):
        with pytest.raises(SpecError):
            check("dp\n")
    assert check_name("dp") == "dp" and parse_spec(" dp@3 ") == ("dp", 3)


# ---------------------------------------------------------------------------- sweep size
def grid(n: int) -> str:
    return f'output = "out"\nscenario = "small"\n[grid]\nseed = [{", ".join(map(str, range(n)))}]\n'


def test_a_sweep_of_too_many_points_is_refused_at_once(here: Path) -> None:
    from edlc.lifecycle.sweep.spec import MAX_POINTS

    (here / "s.toml").write_text(grid(MAX_POINTS + 1))
    assert_one_line_error(
        ["sweep", "s.toml", "--dry-run"], "s.toml", f"{MAX_POINTS + 1:,} points", f"{MAX_POINTS:,}"
    )
    # a cross product that would never finish expanding: refused before it is built
    values = ", ".join(str(i) for i in range(1, 101))
    (here / "s.toml").write_text(
        f'output = "out"\nscenario = "small"\n[grid]\nseed = [{values}]\nrobots = [{values}]\n'
        f"ticks = [{values}]\nepisodes = [{values}]\n"
    )
    assert_one_line_error(["sweep", "s.toml", "--dry-run"], "100,000,000 points")
    assert not (here / "out").exists()
