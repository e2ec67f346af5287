"""Forking a recorded run (issue 19): re-created to the fork tick, then continued with changes.

A fork with no change is the parent message for message; a changed fork equals the parent before
its tick and differs from it on; ``replay --verify`` re-creates a fork from its own file.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.experiment import RunConfig, run
from edlc.experiment.fork import ForkChanges, ForkError, fork
from edlc.experiment.verify import first_difference, iter_messages, verify_run
from edlc.record import read_run
from edlc.sim.scenario import load_scenario

runner = CliRunner()


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    return [(topic, t, data) for topic, _, t, data in iter_messages(path)]


def _parent(tmp: Path, world: str, teachers: tuple[str, ...], mix: bool, q: bool) -> Path:
    overrides = {"episodes": 3, "robots": 4, "nodes": 25, "ticks": 20, "world": world}
    if world == "physics":
        overrides |= {"physics.substeps": 4}
    if q:
        overrides["students.controller"] = "q"
    sc = load_scenario("paper-catastrophic", {**overrides, "damage.0.after_episode": 1})
    path = tmp / "parent.mcap"
    run(RunConfig(scenario=sc, teachers=teachers, mix=mix), path)
    return path


SLOW_OK = [HealthCheck.too_slow, HealthCheck.function_scoped_fixture]


@settings(max_examples=8, deadline=None, suppress_health_check=SLOW_OK)
@given(
    world=st.sampled_from(["graph", "physics"]),
    teachers=st.sampled_from([("dp",), ("oracle", "dp-red"), ("dp-black", "oracle")]),
    mix=st.booleans(),
    q=st.booleans(),
    tick=st.integers(0, 59),
)
def test_a_fork_without_change_is_the_parent(tmp_path_factory, world, teachers, mix, q, tick):
    tmp = tmp_path_factory.mktemp("fork")
    parent = _parent(tmp, world, teachers, mix and len(teachers) > 1, q)
    result = fork(parent, tick, tmp / "fork.mcap")
    assert _messages(tmp / "fork.mcap") == _messages(parent)  # every message, from 0 on
    assert result.prefix_messages == sum(1 for _, t, _ in _messages(parent) if t < tick * 10**9)
    info = read_run(tmp / "fork.mcap").info.extra["fork"]
    assert info["chain"] == [{"tick": tick, "changes": ForkChanges().to_dict()}]
    assert len(info["parent_sha256"]) == 64


def test_an_oracle_fork_after_the_damage_diverges_there_and_not_before(tmp_path: Path) -> None:
    parent = _parent(tmp_path, "graph", ("dp",), False, False)
    at = 20  # episode 2 starts right after the damage
    out = tmp_path / "oracle.mcap"
    result = fork(parent, at, out, ForkChanges(teachers=("oracle",)))
    difference, compared, _ = first_difference(parent, out, 10**9)
    assert difference is not None and difference.tick >= at
    assert compared >= result.prefix_messages > 0
    before = [m for m in _messages(parent) if m[1] < at * 10**9]
    assert [m for m in _messages(out) if m[1] < at * 10**9] == before
    episodes = read_run(out).frame("/episodes")
    assert set(episodes[episodes["episode"] >= 2]["teacher"]) == {"oracle"}
    assert set(episodes[episodes["episode"] == 1]["teacher"]) == {"dp"}
    assert verify_run(out).ok  # re-created from the fork's own file
    r = runner.invoke(app, ["report", str(parent), str(out), "--out", str(tmp_path / "rep")])
    assert (
        r.exit_code == 0
        and "oracle" in r.output
        and "oracle" in (tmp_path / "rep" / "index.html").read_text()
    )


def test_a_fork_can_change_the_scenario_and_add_episodes(tmp_path: Path) -> None:
    parent = _parent(tmp_path, "graph", ("dp",), False, False)
    out = tmp_path / "more.mcap"
    fork(parent, 45, out, ForkChanges(overrides={"victims.dropoff_reward": 5.0}, more_episodes=2))
    run_ = read_run(out)
    assert run_.last_tick == 5 * 20 - 1
    drops = run_.frame("/rewards")
    drops = drops[drops["kind"] == "dropoff"]
    assert set(drops[drops["tick"] >= 45]["value"]) <= {5.0}
    assert set(drops[drops["tick"] < 45]["value"]) <= {10000.0}
    assert verify_run(out).ok
    again = fork(out, 70, tmp_path / "again.mcap")  # a fork of a fork
    assert _messages(again.path) == _messages(out)


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--fork-at", "999"], ["fork tick 999", "ticks 0..59"]),
        (["--fork-at", "5", "-t", "oracle,dp"], ["one teacher per teacher"]),
        (["--fork-at", "5", "--set", "robots=2"], ["cannot change robots"]),
        (["--fork-at", "5", "--set", "victims.locate_p=3"], ["victims.locate_p", "<= 1"]),
        (["--fork-at", "5"], ["needs -o"]),
        (["--fork-at", "5", "-t", "nosuch"], ["nosuch"]),
    ],
)
def test_bad_forks_are_one_line(tmp_path: Path, args: list[str], words: list[str]) -> None:
    parent = _parent(tmp_path, "graph", ("dp",), False, False)
    out = [] if "needs -o" in words else ["-o", str(tmp_path / "f.mcap")]
    r = runner.invoke(app, ["replay", str(parent), *args, *out])
    assert r.exit_code in (1, 2), r.output
    text = r.output
    for word in words:
        assert word in text, (word, text)
    assert not (tmp_path / "f.mcap").exists()


def test_the_cli_forks_and_verifies(tmp_path: Path) -> None:
    parent = _parent(tmp_path, "graph", ("dp",), False, False)
    out = tmp_path / "cli.mcap"
    r = runner.invoke(
        app, ["replay", str(parent), "--fork-at", "20", "-t", "oracle", "-o", str(out)]
    )
    assert r.exit_code == 0, r.output
    assert "forked parent.mcap at tick 20 (teachers oracle)" in r.stdout
    r = runner.invoke(app, ["replay", str(out), "--verify"])
    assert r.exit_code == 0 and "verified" in r.output
    with pytest.raises(ForkError, match="is the parent"):
        fork(parent, 3, parent)


def test_runs_record_snapshots_and_a_fork_restores_the_nearest(tmp_path: Path) -> None:
    parent = _parent(tmp_path, "graph", ("oracle", "dp-red"), False, False)
    names = sorted(n for n in read_run(parent).attachments if n.startswith("snapshots/"))
    assert names == [f"snapshots/episode-{e:05d}.npz.zst" for e in (1, 2, 3)]
    said: list[str] = []
    fork(parent, 47, tmp_path / "f.mcap", progress=said.append)
    assert "restoring the snapshot at the start of episode 3" in said
    assert _messages(tmp_path / "f.mcap") == _messages(parent)


def test_a_damaged_snapshot_falls_back_to_re_simulation(tmp_path: Path, monkeypatch) -> None:
    from edlc.experiment.loop import Simulation
    from edlc.experiment.snapshot import SnapshotError, restore

    parent = _parent(tmp_path, "graph", ("dp",), False, False)
    run_ = read_run(parent)
    data = bytearray(run_.attachments["snapshots/episode-00003.npz.zst"].data)
    data[len(data) // 2] ^= 0xFF
    sim = Simulation(RunConfig.from_dict(run_.config))
    with pytest.raises(SnapshotError, match="snapshot does not restore"):
        restore(sim, bytes(data))
    # the same damage in the file's snapshot: the fork says so and re-simulates from tick 0
    monkeypatch.setattr("edlc.experiment.fork._nearest_snapshot", lambda *a: (3, bytes(data)))
    said: list[str] = []
    fork(parent, 47, tmp_path / "f.mcap", progress=said.append)
    assert any(s.startswith("warning: snapshot does not restore") for s in said)
    assert _messages(tmp_path / "f.mcap") == _messages(parent)


def test_a_format_1_snapshot_still_restores(tmp_path: Path) -> None:
    """Runs recorded before format 2 hold every robot's sample slots up to the longest buffer
    (``(N, width)`` rows); they restore to the state a format-2 snapshot gives."""
    import json as json_

    import numpy as np
    import zstandard

    from edlc.experiment.loop import Simulation
    from edlc.experiment.snapshot import SNAPSHOT_PREFIX, capture_npz, compress, restore
    from edlc.teachers.artifacts import read_state, write_state

    sc = load_scenario("small", {"episodes": 3, "robots": 6, "ticks": 30, "victims.locate_p": 0.3})
    config = RunConfig(scenario=sc, teachers=("oracle", "dp"), mix=True)
    run(config, tmp_path / "parent.mcap")
    data = read_run(tmp_path / "parent.mcap").attachments[f"{SNAPSHOT_PREFIX}00003.npz.zst"].data
    state = read_state(zstandard.ZstdDecompressor().decompress(data))
    meta = json_.loads(bytes(state["meta"]).decode())
    assert meta["format"] == 2
    count = state["swarm0.samples.count"]
    assert count.sum() > 0 and state["swarm0.samples.tick"].ndim == 1
    width = int(count.max())
    held = np.arange(width) < count[:, None]
    for name in ("tick", "src", "dst", "cost", "failed", "teacher"):
        flat = state[f"swarm0.samples.{name}"]
        rows = np.zeros((count.size, width), flat.dtype)
        rows[held] = flat
        state[f"swarm0.samples.{name}"] = rows
    state["meta"] = np.frombuffer(json_.dumps({**meta, "format": 1}).encode(), np.uint8)
    old = compress(write_state(state))
    restored = []
    for snapshot in (data, old):
        sim = Simulation(config)
        assert restore(sim, snapshot)[0] == 3
        restored.append(capture_npz(sim, 3, [True, True]))
    assert restored[0] == restored[1]
