"""``edlc replay`` through typer's CliRunner: the summary, the --json stream, the error paths."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from replay_synth import SynthRun
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.record import read_run

runner = CliRunner()


def _json_lines(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def test_summary_when_stdout_is_not_a_terminal(synth: SynthRun) -> None:
    r = runner.invoke(app, ["replay", str(synth.path), "--rate", "1000"])
    assert r.exit_code == 0, r.output
    out = r.stdout
    run = read_run(synth.path)
    total = sum(i.count for i in run.topics.values())
    assert f"run.mcap: ticks 0..23 (24 ticks), episodes 1..3, {total} messages on 11 topics" in out
    for topic, info in run.topics.items():
        assert any(
            line.split()[:3] == [topic, info.schema, str(info.count)] for line in out.splitlines()
        ), topic
    assert "swarms at tick 23" in out and "swarm 0" in out and "swarm 1" in out
    state = run.frame("/swarm/state")
    reward = state[state.swarm == 0].reward.sum()
    assert f"{reward:,.1f}" in out
    assert "\x1b[" not in out  # no terminal control codes


def test_summary_of_a_selection(synth: SynthRun) -> None:
    r = runner.invoke(app, ["replay", str(synth.path), "--episodes", "2", "--exclude", "poses"])
    assert r.exit_code == 0, r.output
    run = read_run(
        synth.path,
        topics=[t for t in read_run(synth.path).topics if "poses" not in t],
        start=8,
        end=16,
    )
    total = sum(i.count for i in run.topics.values())
    assert f"ticks 8..15 (8 ticks), episodes 2..2, {total} messages on 9 topics" in r.stdout
    assert "/swarm/poses" not in r.stdout


def test_json_stream_matches_read_run(synth: SynthRun) -> None:
    r = runner.invoke(
        app,
        [
            "replay",
            str(synth.path),
            "--json",
            "--start",
            "5",
            "--end",
            "17",
            "--topics",
            "^/(swarm|rewards|messages|episodes)",
        ],
    )
    assert r.exit_code == 0, r.output
    records = _json_lines(r.stdout)
    topics = [
        "/episodes",
        "/messages",
        "/rewards",
        "/swarm/1/poses",
        "/swarm/poses",
        "/swarm/state",
    ]
    ref = read_run(synth.path, topics=topics, start=5, end=17)
    counts: dict[str, int] = {}
    for rec in records:
        counts[rec["topic"]] = counts.get(rec["topic"], 0) + 1
        assert set(rec) == {
            "topic",
            "tick",
            "episode",
            "sequence",
            "log_time",
            "publish_time",
            "data",
        }
        assert rec["log_time"] == rec["tick"] * 500_000_000
        assert rec["episode"] == rec["tick"] // 8 + 1
    assert counts == {t: ref.topics[t].count for t in topics if ref.topics[t].count}
    state = ref.frame("/swarm/state")
    got = [
        (rec["tick"], rec["data"]["swarm"], r_, node)
        for rec in records
        if rec["topic"] == "/swarm/state"
        for r_, node in enumerate(rec["data"]["node"])
    ]
    assert got == list(zip(state.tick, state.swarm, state.robot, state.node, strict=True))
    msgs = ref.frame("/messages")
    senders = [
        m["sender"]
        for rec in records
        if rec["topic"] == "/messages"
        for m in rec["data"]["messages"]
    ]
    assert senders == msgs["sender"].tolist()
    episodes = [rec["data"] for rec in records if rec["topic"] == "/episodes"]
    assert [(e["episode"], e["teacher"], e["reward"]) for e in episodes] == list(
        zip(
            ref.frame("/episodes").episode,
            ref.frame("/episodes").teacher,
            ref.frame("/episodes").reward,
            strict=True,
        )
    )


def test_json_of_an_empty_selection_is_empty(synth: SynthRun) -> None:
    r = runner.invoke(app, ["replay", str(synth.path), "--json", "--topics", "^/nothing$"])
    assert r.exit_code == 0 and r.stdout == ""


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--episodes", "x:y"], "bad episode range 'x:y'"),
        (["--episodes", "0:2"], "episodes are counted from 1"),
        (["--episodes", "3:1"], "3 > 1"),
        (["--episodes", "7:"], "no episode in 7: (the run has episodes 1..3)"),
        (["--topics", "("], "bad --topics regular expression"),
        (["--start", "9", "--end", "3"], "--start (9) must be less than --end (3)"),
    ],
)
def test_selection_errors_are_one_line(synth: SynthRun, args: list[str], message: str) -> None:
    r = runner.invoke(app, ["replay", str(synth.path), *args])
    assert r.exit_code == 1, r.output
    assert r.stdout == ""
    assert r.stderr.startswith("error: ") and message in r.stderr
    assert r.stderr.count("\n") == 1


def test_file_errors_are_one_line(tmp_path: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("not an mcap file\n")
    cases = [
        (tmp_path / "missing.mcap", "no such file"),
        (text, "is not an MCAP file"),
        (tmp_path, "is a directory"),
    ]
    for command in (["replay"], ["replay", "--json"], ["diff"]):
        for path, message in cases:
            extra = [str(path)] if command[0] == "diff" else []
            r = runner.invoke(app, [command[0], str(path), *extra, *command[1:]])
            assert r.exit_code == 1, (command, path, r.output)
            assert r.stderr.startswith("error: ") and message in r.stderr, r.stderr
            assert r.stderr.count("\n") == 1 and "Traceback" not in r.output


def test_negative_tick_is_a_usage_error(synth: SynthRun) -> None:
    r = runner.invoke(app, ["replay", str(synth.path), "--start", "-1"])
    assert r.exit_code == 2


def test_rerun_without_a_display_fails_cleanly(
    synth: SynthRun, monkeypatch: pytest.MonkeyPatch
) -> None:
    if not sys.platform.startswith("linux"):
        pytest.skip("the no-display check is for Linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    r = runner.invoke(app, ["replay", str(synth.path), "--rerun"])
    assert r.exit_code == 1
    assert r.stderr.startswith("error: cannot start the Rerun viewer: no display")
    assert r.stderr.count("\n") == 1


def test_verify_cannot_be_combined(synth: SynthRun) -> None:
    r = runner.invoke(app, ["replay", str(synth.path), "--verify", "--json"])
    assert r.exit_code == 2


def test_verify_of_a_run_without_config_fails_in_one_line(synth: SynthRun) -> None:
    # The synthetic run has no re-simulatable config: verification must fail, in one line.
    r = runner.invoke(app, ["replay", str(synth.path), "--verify"])
    assert r.exit_code == 1
    assert "Traceback" not in r.output


def test_a_truncated_run_plays_what_can_be_read(synth: SynthRun, tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    data = synth.path.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.3)])  # episode 1 survives (flushed), the rest not
    with pytest.warns(UserWarning):
        ref = read_run(cut)
    assert (
        0
        < sum(i.count for i in ref.topics.values())
        < sum(i.count for i in read_run(synth.path).topics.values())
    )
    r = runner.invoke(app, ["replay", str(cut), "--json"])
    assert r.exit_code == 0
    assert r.stderr.startswith("warning: ") and "incomplete" in r.stderr
    counts: dict[str, int] = {}
    for rec in _json_lines(r.stdout):
        counts[rec["topic"]] = counts.get(rec["topic"], 0) + 1
    assert counts == {t: i.count for t, i in ref.topics.items() if i.count}
