"""``edlc cut`` (issue 29): some episodes of a run as a self-contained run file.

A cut around the damage of a catastrophic run verifies on its own (``replay --verify``), its
diff against the same range of the parent is empty, it keeps every channel and the attachments,
and its run record names the parent's sha256 and the range.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.experiment import RunConfig, run
from edlc.experiment.cut import CutError, cut
from edlc.experiment.fork import fork
from edlc.experiment.verify import iter_messages, verify_run
from edlc.record import read_run
from edlc.replay.diff import diff_runs
from edlc.sim.scenario import load_scenario

runner = CliRunner()
TICKS = 20
NS = 10**9


@pytest.fixture(scope="module")
def parent(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small catastrophic run: 24 episodes of 20 ticks, the damage after episode 12."""
    sc = load_scenario(
        "paper-catastrophic",
        {"episodes": 24, "robots": 5, "nodes": 30, "ticks": TICKS, "damage.0.after_episode": 12},
    )
    path = tmp_path_factory.mktemp("cut") / "cat.mcap"
    run(RunConfig(scenario=sc, teachers=("dp",)), path)
    return path


def _channels(path: Path) -> set[tuple[str, str]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return {(c.topic, summary.schemas[c.schema_id].name) for c in summary.channels.values()}


def test_a_cut_around_the_damage_verifies_and_equals_the_parents_range(parent, tmp_path):
    out = tmp_path / "damage.mcap"
    r = runner.invoke(app, ["cut", str(parent), "--episodes", "12:14", "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "episodes 12..14" in r.stdout
    assert verify_run(out).ok  # re-created from its own start snapshot
    r = runner.invoke(app, ["replay", str(out), "--verify"])
    assert r.exit_code == 0 and "verified" in r.stdout
    r = runner.invoke(app, ["diff", str(out), str(parent), "--episodes", "12:14"])
    assert r.exit_code == 0 and r.stdout.startswith("identical"), r.output
    assert diff_runs(out, parent, episodes=(12, 14)).identical
    assert not diff_runs(out, parent, episodes=(12, 15)).identical  # the range is the cut's
    # the damage is in the cut: the world event at the start of episode 13
    events = read_run(out).frame("/world/events")
    assert list(events["tick"]) == [12 * TICKS]
    # every message of the range is the parent's, and before it only the latched state
    mine = [(t, n, d) for t, _, n, d in iter_messages(out)]
    theirs = [(t, n, d) for t, _, n, d in iter_messages(parent)]
    lo, hi = 11 * TICKS * NS, 14 * TICKS * NS
    assert [m for m in mine if m[1] >= lo] == [m for m in theirs if lo <= m[1] < hi]
    latched = [m for m in mine if m[1] < lo]
    assert {t for t, _, _ in latched} == {"/world/graph", "/teachers/dp/model"}
    for topic, log_time, data in latched:  # the last of the topic before the range
        assert (topic, log_time, data) == [m for m in theirs if m[0] == topic and m[1] < lo][-1]


def test_a_cut_keeps_channels_attachments_and_its_lineage(parent, tmp_path):
    out = tmp_path / "one.mcap"
    result = cut(parent, (3, 3), out)
    assert (result.first, result.last) == (3, 3)
    assert _channels(out) == _channels(parent)  # also channels with no message in the range
    assert not read_run(out).frame("/world/events").shape[0]  # (an empty channel: no damage)
    attachments = read_run(out).attachments
    parents = read_run(parent).attachments
    for name in ("scenario.toml", "xbt/design.json", "teachers/dp.npz"):
        assert attachments[name].data == parents[name].data
    assert "snapshots/episode-00003.npz.zst" in attachments
    info = read_run(out).info
    lineage = info.extra["cut"]
    assert lineage["parent_sha256"] == hashlib.sha256(parent.read_bytes()).hexdigest()
    assert lineage["episodes"] == [3, 3] and lineage["ticks"] == [2 * TICKS, 3 * TICKS]
    assert info.config == read_run(parent).info.config
    assert verify_run(out).ok


def test_a_cut_is_deterministic_and_a_cut_of_a_cut_verifies(parent, tmp_path):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    cut(parent, (12, 16), a)
    cut(parent, (12, 16), b)
    assert a.read_bytes() == b.read_bytes()
    inner = tmp_path / "inner.mcap"
    result = cut(a, (13, 14), inner)  # from a's own snapshots (its start or the run's every 2nd)
    assert result.restored >= 12
    assert verify_run(inner).ok
    assert diff_runs(inner, parent, episodes=(13, 14)).identical
    with pytest.raises(CutError, match=r"episodes 12\.\.16"):
        cut(a, (2, 3), tmp_path / "outside.mcap")


def test_the_whole_run_as_a_cut_is_the_run(parent, tmp_path):
    out = tmp_path / "all.mcap"
    cut(parent, (None, None), out)
    assert [m[2:] for m in iter_messages(out)] == [m[2:] for m in iter_messages(parent)]
    assert diff_runs(out, parent).identical


def test_bad_cuts_are_one_line_errors(parent, tmp_path):
    cases = [
        (["--episodes", "30:31"], "the run has episodes 1..24"),
        (["--episodes", "5:2"], "5 > 2"),
        (["--episodes", "x"], "bad episode range"),
    ]
    for args, message in cases:
        r = runner.invoke(app, ["cut", str(parent), *args, "-o", str(tmp_path / "x.mcap")])
        assert r.exit_code == 1 and message in r.stderr, r.output
        assert r.stderr.count("\n") == 1 and "Traceback" not in r.output
    r = runner.invoke(app, ["cut", str(tmp_path / "none.mcap"), "--episodes", "1", "-o", "x"])
    assert r.exit_code == 1 and "no such file" in r.stderr
    r = runner.invoke(app, ["cut", str(parent), "--episodes", "1", "-o", str(parent)])
    assert r.exit_code == 1 and "is the run being cut" in r.stderr
    forked = tmp_path / "fork.mcap"
    fork(parent, 30, forked)
    r = runner.invoke(app, ["cut", str(forked), "--episodes", "2", "-o", str(tmp_path / "f")])
    assert r.exit_code == 1 and "is a fork" in r.stderr
    assert not (tmp_path / "x.mcap").exists() and not list(tmp_path.glob("*.partial"))


def test_a_run_without_snapshots_is_refused(tmp_path):
    sc = load_scenario(
        "small", {"episodes": 2, "ticks": 10, "world": "physics", "physics.substeps": 4}
    )
    path = tmp_path / "physics.mcap"
    run(RunConfig(scenario=sc, teachers=("dp",)), path)
    with pytest.raises(CutError, match="no snapshots"):
        cut(path, (2, 2), tmp_path / "cut.mcap")
    assert not (tmp_path / "cut.mcap").exists()
