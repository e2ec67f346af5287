"""Sweep specs: loading, expansion into named points, one-line errors (no runs here)."""

from __future__ import annotations

import itertools
import re
import tempfile
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from edlc.experiment import RunConfig
from edlc.lifecycle.sweep import SweepError, load_sweep
from edlc.lifecycle.sweep.spec import point_name
from edlc.sim.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "datasets" / "sweeps" / "tiny.toml"
PAPER = REPO / "datasets" / "sweeps" / "paper-seeds.toml"
SAFE = re.compile(r"^[A-Za-z0-9.+=_-]+$")


def write(folder: Path, text: str, name: str = "spec.toml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def test_tiny_spec_expands_to_four_named_points():
    sweep = load_sweep(TINY)
    assert [p.name for p in sweep.points] == [
        "small__teacher-oracle__seed-0",
        "small__teacher-dp__seed-0",
        "small__teacher-oracle__seed-1",
        "small__teacher-dp__seed-1",
    ]
    assert sweep.output == REPO / "sweeps" / "tiny"  # relative to the spec's folder
    assert sweep.path(sweep.points[0]) == REPO / "sweeps" / "tiny" / (
        "small__teacher-oracle__seed-0.mcap"
    )


def test_paper_spec_is_sixty_valid_points():
    sweep = load_sweep(PAPER)
    assert len(sweep.points) == 60
    assert {p.scenario for p in sweep.points} == {
        "paper-static",
        "paper-catastrophic",
        "paper-gradual",
    }
    for point in sweep.points[:6]:  # every scenario with both teachers: damage stays valid
        point.config()


def test_point_config_is_the_scenario_with_its_overrides(tmp_path):
    sweep = load_sweep(TINY, output=tmp_path)
    point = sweep.points[1]
    expected = load_scenario("small", {"episodes": 2, "ticks": 20, "robots": 3, "seed": 0})
    config = point.config()
    assert config.scenario == expected
    assert config == RunConfig(scenario=expected, teachers=("dp",))


def test_output_override_and_absolute_output(tmp_path):
    spec = write(tmp_path, f'output = "{tmp_path / "abs"}"\n[grid]\nseed = [1]\n')
    assert load_sweep(spec).output == tmp_path / "abs"
    assert load_sweep(spec, output=tmp_path / "x").output == tmp_path / "x"


def test_dotted_params_tables_points_and_defaults(tmp_path):
    spec = write(
        tmp_path,
        """
output = "out"
teacher = "oracle,dp"
[grid]
scenario = ["small"]
"channel.noise" = [0, 0.05]
[grid.victims]
locate_p = [0.5]
[overrides]
episodes = 3
[[points]]
scenario = "small"
teacher = "dp"
robots = 2
[[points]]
scenario = "small"
"channel.noise" = 0
"victims.locate_p" = 0.5
""",
    )
    sweep = load_sweep(spec)
    names = [p.name for p in sweep.points]
    assert names == [
        "small__teacher-oracle+dp__channel.noise-0__victims.locate_p-0.5",
        "small__teacher-oracle+dp__channel.noise-0.05__victims.locate_p-0.5",
        "small__teacher-dp__robots-2",
    ]  # the second explicit point repeats a grid point: kept once
    first = sweep.points[0]
    assert first.teachers == ("oracle", "dp")
    assert first.scenario_overrides() == {
        "episodes": 3,
        "channel.noise": 0,
        "victims.locate_p": 0.5,
    }
    config = first.config()
    assert config.scenario.channel.noise == 0
    assert config.scenario.victims.locate_p == 0.5
    assert config.scenario.episodes == 3
    assert sweep.points[2].config().scenario.robots == 2


def test_scenario_file_relative_to_the_spec(tmp_path):
    (tmp_path / "sc").mkdir()
    write(tmp_path / "sc", 'base = "small"\nrobots = 4\n', "mine.toml")
    spec = write(tmp_path, 'output = "o"\n[grid]\nscenario = ["sc/mine.toml"]\n')
    (point,) = load_sweep(spec).points
    assert point.name == "mine__teacher-dp"
    assert point.config().scenario.robots == 4


def test_an_invalid_point_fails_the_spec_before_anything_runs(tmp_path):
    spec = write(tmp_path, 'output = "o"\n[grid]\nscenario = ["small"]\nrobots = [3, 0]\n')
    with pytest.raises(SweepError, match=r"1 of 2 points are invalid, nothing was run: point "
                       r"small__teacher-dp__robots-0: override: robots: must be > 0"):  # fmt: skip
        load_sweep(spec)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('output = "o"\nworkers = 3\n', "spec.toml: workers: unknown field"),
        ("[grid]\nseed = [1]\n", "spec.toml: output: required"),
        ('output = "o"\n[grid]\nseed = 3\n', "spec.toml: grid.seed: must be a list of values"),
        ('output = "o"\n[grid]\nseed = [1, -2]\n', "spec.toml: grid.seed: must be an integer"),
        ('output = "o"\n[grid]\nseed = []\n', "spec.toml: grid.seed: must not be empty"),
        (
            'output = "o"\n[grid]\nrobot = [3]\n',
            "spec.toml: grid.robot: 'robot' is not a scenario parameter (did you mean 'robots'?)",
        ),
        (
            'output = "o"\n[grid]\n"channel.nois" = [0]\n',
            "spec.toml: grid.channel.nois: 'channel.nois' is not a scenario parameter",
        ),
        ('output = "o"\n[grid]\nteacher = [1]\n', "spec.toml: grid.teacher: must be a teacher"),
        ('output = "o"\n[grid]\nmix = ["yes"]\n', "spec.toml: grid.mix: must be true or false"),
        (
            'output = "o"\n[overrides]\nteacher = "dp"\n',
            "spec.toml: overrides.teacher: not a scenario parameter",
        ),
        ('output = "o"\nengine = "fast"\n', "spec.toml: engine: must be one of"),
        (
            'output = "o"\n[grid]\nscenario = ["nope"]\n',
            "spec.toml: grid.scenario: unknown scenario 'nope'",
        ),
        ('output = "o"\n[grid]\nscenario = ["missing.toml"]\n', "spec.toml: grid.scenario: /"),
        ('output = "o"\n[grid\n', "spec.toml: invalid TOML"),
        ('output = "o"\n[[points]]\nsed = 1\n', "spec.toml: points.0.sed: 'sed' is not a"),
    ],
)
def test_bad_specs_are_one_line_errors(tmp_path, text, expected):
    spec = write(tmp_path, text)
    with pytest.raises(SweepError) as info:
        load_sweep(spec)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(expected), message


def test_missing_spec_file(tmp_path):
    with pytest.raises(SweepError, match="no such sweep spec"):
        load_sweep(tmp_path / "nope.toml")


def test_colliding_names_are_an_error(tmp_path):
    spec = write(tmp_path, 'output = "o"\n[grid]\nteacher = ["a@1", "a=1"]\n')
    with pytest.raises(SweepError, match="same name"):
        load_sweep(spec)


values = st.one_of(
    st.integers(-5, 10**6),
    st.floats(allow_nan=False, allow_infinity=False),
    st.booleans(),
    st.text(max_size=40),
)


@settings(max_examples=60, deadline=None)
@given(
    scenario=st.text(min_size=1, max_size=30),
    teachers=st.lists(st.text(min_size=1, max_size=20), min_size=1, max_size=3),
    keys=st.dictionaries(
        st.sampled_from(["robots", "channel.noise", "victims.locate_p", "mix", "seed"]),
        values,
        max_size=4,
    ),
)
def test_names_are_filesystem_safe_and_stable(scenario, teachers, keys):
    name = point_name(scenario, tuple(teachers), keys)
    assert SAFE.match(name), name
    assert len(name) <= 180
    assert name == point_name(scenario, tuple(teachers), dict(reversed(list(keys.items()))))


@settings(max_examples=15, deadline=None)
@given(
    seeds=st.lists(st.integers(0, 50), min_size=1, max_size=4, unique=True),
    teachers=st.lists(
        st.sampled_from(["oracle", "dp", "oracle,dp"]), min_size=1, max_size=3, unique=True
    ),
    robots=st.lists(st.integers(1, 9), min_size=1, max_size=3, unique=True),
)
def test_grid_is_the_cross_product_in_order(seeds, teachers, robots):
    with tempfile.TemporaryDirectory() as tmp:
        spec = write(
            Path(tmp),
            f'output = "o"\n[grid]\nscenario = ["small"]\nseed = {seeds}\n'
            f"teacher = {teachers!r}\nrobots = {robots}\n".replace("'", '"'),
        )
        points = load_sweep(spec).points
    combos = list(itertools.product(seeds, teachers, robots))
    assert len(points) == len(combos) == len({p.name for p in points})
    for point, (seed, teacher, robot) in zip(points, combos, strict=True):
        assert (point.seed, point.teacher, point.params) == (seed, teacher, {"robots": robot})
