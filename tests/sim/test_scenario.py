"""Scenarios: presets, TOML loading with base and overrides, validation messages, round trip."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from edlc.errors import EdlcError
from edlc.sim.scenario import DamageEvent, Scenario, ScenarioError, load_scenario
from edlc.sim.scenario.presets import PRESETS, preset, preset_names

DATASETS = Path(__file__).resolve().parents[2] / "datasets" / "scenarios"


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def error_of(*args, **kwargs) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    assert isinstance(info.value, EdlcError)
    return message


def test_paper_static_values():
    s = load_scenario("paper-static")
    assert (s.nodes, s.size, s.robots, s.episodes, s.ticks) == (200, 500, 50, 100, 250)
    assert s.n_sites == 10 and s.world == "graph" and s.dt == 1.0
    assert (s.graph.slack, s.graph.p_delete, s.graph.p_add, s.graph.reconnect) == (
        1.0,
        0.9,
        0.1,
        True,
    )
    v = s.victims
    assert (v.locate_p, v.pickup_reward, v.dropoff_reward, v.retarget_p) == (
        0.3,
        10.0,
        10000.0,
        0.1,
    )
    assert s.failure_penalty == 100.0
    tm = s.teacher_map
    assert (tm.missing, tm.extra, tm.cost_noise, tm.reconnect) == (0.1, 0.05, None, False)
    assert s.damage == ()


def test_paper_damage_presets():
    cat = load_scenario("paper-catastrophic").damage
    assert cat == (DamageEvent(after_episode=25, p_delete=0.5, p_add=0.1, cost_noise=0.5),)
    grad = load_scenario("paper-gradual").damage
    assert grad == (DamageEvent(every=10, p_delete=0.15, p_add=0.025, cost_noise=0.25),)
    assert all(e.reconnect and e.noise_mode == "absolute" for e in cat + grad)
    assert (
        set(preset_names())
        == set(PRESETS)
        >= {"paper-static", "paper-catastrophic", "paper-gradual", "small"}
    )


def test_damage_schedule():
    cat = load_scenario("paper-catastrophic")
    assert [c for c in range(101) if cat.damage_after(c)] == [25]
    grad = load_scenario("paper-gradual")
    assert [c for c in range(101) if grad.damage_after(c)] == list(range(10, 101, 10))


@pytest.mark.parametrize("name", list(PRESETS))
def test_preset_toml_round_trip(name):
    s = preset(name)
    text = s.to_toml()
    assert Scenario.from_toml(text) == s
    assert Scenario.from_toml(text).to_toml() == text
    assert s.digest() == Scenario.from_toml(text).digest()


@settings(max_examples=60, deadline=None)
@given(
    name=st.text(min_size=1, max_size=20),
    description=st.text(max_size=40),
    robots=st.integers(1, 10_000),
    seed=st.integers(0, 2**63 - 1),
    dt=st.floats(min_value=1e-9, max_value=1e5),  # 25,000 ticks of 1e5 s: within int64 ns
    locate=st.floats(0, 1),
    reward=st.floats(allow_nan=False, allow_infinity=False),
    noise=st.none() | st.floats(0, 1e6),
    events=st.lists(
        st.tuples(st.booleans(), st.integers(1, 100), st.floats(0, 1), st.floats(0, 1)), max_size=3
    ),
    physics=st.fixed_dictionaries(
        {},
        optional={
            "substeps": st.integers(1, 10_000),
            "speed": st.integers(1, 100) | st.floats(0.01, 1e6),  # an int stays an int
            "collisions": st.booleans(),
            "arrival_radius": st.floats(0.01, 1e3),
        },
    ),
)
def test_toml_round_trip_is_exact(
    name, description, robots, seed, dt, locate, reward, noise, events, physics
):
    damage = [
        {"every" if every else "after_episode": n, "p_delete": pd, "p_add": pa}
        for every, n, pd, pa in events
    ]
    s = load_scenario(
        "paper-static",
        {
            "name": name,
            "description": description,
            "robots": robots,
            "seed": seed,
            "dt": dt,
            "victims.locate_p": locate,
            "victims.dropoff_reward": reward,
            "teacher_map.cost_noise": noise,
            "damage": damage,
            "physics": physics,
        },
    )
    back = Scenario.from_toml(s.to_toml())
    assert back == s
    assert back.to_dict() == s.to_dict()


def test_dataset_files_match_presets():
    assert load_scenario(DATASETS / "paper-static.toml") == preset("paper-static")
    assert load_scenario(DATASETS / "catastrophic.toml") == preset("paper-catastrophic")
    assert load_scenario(DATASETS / "gradual.toml") == preset("paper-gradual")
    small = load_scenario(str(DATASETS / "small.toml"))
    assert (small.name, small.nodes, small.robots, small.episodes, small.ticks, small.seed) == (
        "small",
        30,
        5,
        10,
        50,
        7,
    )
    assert small.n_sites == 2


def test_file_overrides_base_and_overrides_come_last(tmp_path):
    path = write(
        tmp_path, "mine.toml", 'base = "paper-gradual"\nrobots = 7\n[victims]\nlocate_p = 0.5\n'
    )
    s = load_scenario(path)
    assert s.name == "mine"  # named after the file
    assert s.robots == 7 and s.victims.locate_p == 0.5
    assert s.victims.dropoff_reward == 10000.0  # tables merge key by key
    assert s.damage == preset("paper-gradual").damage
    s2 = load_scenario(path, {"robots": 9, "victims.retarget_p": 0.2, "damage": []})
    assert s2.robots == 9 and s2.victims.retarget_p == 0.2 and s2.damage == ()
    assert s2.victims.locate_p == 0.5
    with pytest.raises(ScenarioError, match=r"override: victims\.retarget_p: must be a number"):
        load_scenario(path, {"victims.retarget_p": "0.2"})  # strict: no strings for numbers


def test_base_may_be_a_relative_file(tmp_path):
    write(tmp_path, "parent.toml", 'base = "small"\nname = "parent"\nrobots = 3\n')
    sub = tmp_path / "sub"
    sub.mkdir()
    child = write(sub, "child.toml", 'base = "../parent.toml"\nticks = 20\n')
    s = load_scenario(child)
    assert (s.name, s.robots, s.ticks, s.nodes) == ("child", 3, 20, 30)


def test_base_loop_is_reported(tmp_path):
    write(tmp_path, "a.toml", 'base = "b.toml"\n')
    write(tmp_path, "b.toml", 'base = "a.toml"\n')
    assert "loops" in error_of(tmp_path / "a.toml")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("robots = 0\n", "bad.toml: robots: must be > 0"),
        ("robots = -3\nticks = 0\n", "bad.toml: robots: must be > 0; bad.toml: ticks: must be > 0"),
        ("robotz = 3\n", "bad.toml: robotz: unknown field"),
        ("[victims]\nfoo = 1\n", "bad.toml: victims.foo: unknown field"),
        ("[victims]\nlocate_p = 1.5\n", "bad.toml: victims.locate_p: must be <= 1.0"),
        ('world = "moon"\n', "bad.toml: world: must be one of 'graph' or 'physics'"),
        ('robots = "many"\n', "bad.toml: robots: must be an integer"),
        ("robots = 2.5\n", "bad.toml: robots: must be an integer"),
        ("victims = 3\n", "bad.toml: victims: must be a table"),
        (
            "[[damage]]\np_delete = 0.1\np_add = 0.0\n",
            "bad.toml: damage.0: give exactly one of after_episode and every",
        ),
        ("[[damage]]\nevery = 5\np_add = 0.0\n", "bad.toml: damage.0.p_delete: required"),
        (
            "[[damage]]\nafter_episode = 101\np_delete = 0.1\np_add = 0.0\n",
            "bad.toml: damage.0.after_episode: must be <= episodes (100)",
        ),
        ("nodes = 10\n[graph]\nsites = 10\n", "bad.toml: graph.sites: must be < nodes (10 >= 10)"),
        ('name = ""\n', "bad.toml: name: must not be empty"),
        ("base = 3\n", "bad.toml: base: must be a preset name or a file path"),
    ],
)
def test_validation_messages(tmp_path, text, expected):
    path = write(
        tmp_path,
        "bad.toml",
        'base = "paper-static"\n' + text if not text.startswith("base") else text,
    )
    assert error_of(path) == expected


def test_invalid_toml_is_one_line(tmp_path):
    path = write(tmp_path, "broken.toml", "robots = = 3\n")
    message = error_of(path)
    assert message.startswith("broken.toml: invalid TOML:")


def test_missing_file_and_unknown_preset(tmp_path):
    assert "no such scenario file" in error_of(tmp_path / "nope.toml")
    message = error_of("paper-statik")
    assert "unknown scenario 'paper-statik'" in message and "paper-static" in message


def test_override_errors_are_labelled(tmp_path):
    assert error_of("small", {"robots": 0}) == "override: robots: must be > 0"
    assert error_of("small", {"victims.nope": 1}) == "override: victims.nope: unknown field"
    assert "robots is not a table" in error_of("small", {"robots.x": 1})
    assert "no element damage.0" in error_of("small", {"damage.0.p_delete": 0.2})
    cat = load_scenario("paper-catastrophic", {"damage.0.p_delete": 0.2})
    assert cat.damage[0].p_delete == 0.2


def test_scenarios_are_frozen():
    s = preset("small")
    with pytest.raises(ValueError):
        s.robots = 3  # type: ignore[misc]


def test_with_overrides():
    s = preset("small").with_overrides({"seed": 3})
    assert s.seed == 3 and s.name == "small"


def test_scenario_builds_worlds_deterministically():
    s = preset("small")
    g1 = s.generate_graph(np.random.default_rng(s.seed))
    g2 = s.generate_graph(np.random.default_rng(s.seed))
    assert g1 == g2 and g1.n_nodes == 30 and g1.sites.tolist() == [1, 2]
    tm = s.teacher_map.apply(g1, np.random.default_rng(1))
    assert tm.n_nodes == 30 and tm != g1
    event = preset("paper-catastrophic").damage[0]
    hit = event.apply(g1, np.random.default_rng(2))
    assert hit.is_strongly_connected() and hit != g1


def test_to_dict_is_plain():
    d = preset("paper-gradual").to_dict()
    assert isinstance(d["damage"], list) and isinstance(d["damage"][0], dict)
    assert d["teacher_map"]["cost_noise"] is None
    assert Scenario.model_validate(d) == preset("paper-gradual")


def test_original_rules_are_scenario_options_with_the_improved_rules_as_default():
    sc = load_scenario("paper-catastrophic")
    assert (sc.students.fallback, sc.students.loop_guard) == ("random", True)
    original = load_scenario(
        "paper-catastrophic", {"students.fallback": "first", "students.loop_guard": False}
    )
    assert (original.students.fallback, original.students.loop_guard) == ("first", False)
    with pytest.raises(ScenarioError, match=r"students\.fallback"):
        load_scenario("small", {"students.fallback": "nearest"})
