"""``edlc replay --rrd``: the .rrd is checked with the bundled ``rerun`` CLI (verify, print, stats).

``rerun rrd print`` lists one line per chunk (``with N rows ... - /entity - data columns``);
``-vv`` adds the chunk's index columns, ``-vvv`` its data, which is parsed back here.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from replay_synth import TEACHERS, SynthRun
from typer.testing import CliRunner
from viewer_shots import screenshot

from edlc.cli.app import app
from edlc.record import read_run

RERUN = Path(sys.executable).parent / "rerun"
runner = CliRunner()


def _rerun(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(RERUN), *args], capture_output=True, text=True, timeout=120, check=False
    )


_DATA = (
    "Points2D:positions",
    "LineStrips2D:strips",
    "Scalars:scalars",
    "TextLog:text",
    "AnnotationContext:context",
)


def _chunks(rrd: Path) -> list[tuple[str, int, list[str]]]:
    """(entity, rows, data columns) of every chunk (``rerun rrd print``)."""
    out = _rerun("rrd", "print", str(rrd))
    assert out.returncode == 0, out.stderr
    chunks = []
    for line in out.stdout.splitlines():
        m = re.search(r"with (\d+) rows .* - (/\S+) - data columns: \[(.*)\]", line)
        if m:
            chunks.append((m.group(2), int(m.group(1)), m.group(3).split()))
    return chunks


def _rows(rrd: Path) -> dict[str, int]:
    """Entity -> rows of its data (not of its static style, e.g. SeriesLines colours)."""
    rows: dict[str, int] = {}
    for entity, n, columns in _chunks(rrd):
        if any(c in _DATA for c in columns):
            rows[entity] = rows.get(entity, 0) + n
    return rows


def _table(rrd: Path, entity: str) -> list[dict[str, str]]:
    """The rows of an entity's chunks as column -> cell text (``rerun rrd print -vvv``)."""
    out = _rerun("rrd", "print", "-vvv", "--entity", entity, str(rrd))
    assert out.returncode == 0, out.stderr
    header: list[str] = []
    rows = []
    for line in out.stdout.splitlines():
        cells = [c.strip(" │") for c in line.split("┆")]
        if len(cells) > 1 and cells[0] == "RowId":
            header = cells
        elif len(cells) > 1 and cells[0].startswith("row_") and "tick" in header:
            rows.append(dict(zip(header, cells, strict=True)))  # not the static chunks
    return rows


@pytest.fixture(scope="module")
def rrd(synth: SynthRun, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rrd") / "run.rrd"
    r = runner.invoke(app, ["replay", str(synth.path), "--rrd", str(out)])
    assert r.exit_code == 0, r.output
    assert re.fullmatch(r"wrote \d+ rows on \d+ entities to .*run\.rrd\n", r.stdout)
    return out


def test_rrd_verifies(rrd: Path) -> None:
    assert RERUN.exists(), f"rerun CLI not found at {RERUN} (rerun-sdk is a dependency)"
    v = _rerun("rrd", "verify", str(rrd))
    assert v.returncode == 0, v.stderr


def test_rrd_has_one_row_per_tick_and_snapshot(rrd: Path, synth: SynthRun) -> None:
    rows = _rows(rrd)
    run = read_run(synth.path)
    for name in ("edges", "nodes", "home", "victims"):
        assert rows[f"/world/graph/{name}"] == len(synth.graph_ticks) == 2
    for swarm in (0, 1):
        assert rows[f"/world/swarm{swarm}/robots"] == synth.ticks
        for series in (
            "activity/idle",
            "activity/explore",
            "carrying",
            "reward/tick",
            "reward/cumulative",
        ):
            assert rows[f"/swarm{swarm}/{series}"] == synth.ticks
    for teacher in TEACHERS:
        for field in ("reward", "epsilon", "model_error", "deliveries"):
            assert rows[f"/episodes/{field}/{teacher}"] == synth.episodes
    assert rows["/messages/log"] == len(run.frame("/messages"))
    assert rows["/messages/count/plan"] == len(synth.message_ticks)
    assert rows["/events"] == 1 and rows["/log"] == 4
    assert rows["/xbt/visits/root"] == synth.ticks
    assert rows["/xbt/status/running"] == synth.ticks
    assert rows["/world"] == 1  # the annotation context (teacher classes)


def test_rrd_timelines_are_tick_and_sim_time_only(rrd: Path) -> None:
    out = _rerun("rrd", "print", "-vv", "--entity", "/world/swarm0/robots", str(rrd))
    assert out.returncode == 0
    assert "index_name: tick" in out.stdout and "index_name: sim_time" in out.stdout
    assert "log_time" not in out.stdout and "log_tick" not in out.stdout
    stats = _rerun("rrd", "stats", str(rrd))
    assert stats.returncode == 0, stats.stderr
    assert "every timeline on every chunk is sorted" in stats.stdout
    assert "/world/swarm1/robots: 1" in stats.stdout and "/episodes/reward/dp: 2" in stats.stdout
    data = [(e, c) for e, _, cols in _chunks(rrd) for c in cols if c in _DATA]
    for entity in (
        "/world/graph/edges",
        "/world/swarm1/robots",
        "/episodes/reward/dp",
        "/messages/log",
        "/xbt/visits/root/3/move",
        "/swarm0/activity/home",
    ):
        # One data chunk per entity: bulk-logged with one send_columns call (plus, for the
        # plotted series, one static chunk with the line colour and name).
        assert sum(e == entity for e, _ in data) == 1, entity


def test_rrd_robot_content(rrd: Path, synth: SynthRun) -> None:
    run = read_run(synth.path)
    poses, state = run.frame("/swarm/poses"), run.frame("/swarm/state")
    state = state[state.swarm == 0]
    table = _table(rrd, "/world/swarm0/robots")
    assert [int(r["tick"]) for r in table] == list(range(synth.ticks))
    assert table[3]["sim_time"] == "PT1.5S"  # tick 3 * 0.5 s
    for r in table:
        tick = int(r["tick"])
        xy = np.array(json.loads(r["Points2D:positions"]))
        want = poses[poses.tick == tick][["x", "y"]].to_numpy()
        assert np.allclose(xy, want)
        now = state[state.tick == tick]
        assert json.loads(r["Points2D:class_ids"]) == (now.teacher + 1).tolist()
        radii = np.array(json.loads(r["Points2D:radii"]))
        carrying = now.carrying.to_numpy()
        small = radii[~carrying].min() if (~carrying).any() else radii.min() / 2
        assert np.allclose(radii, np.where(carrying, 2 * small, small))


def test_rrd_episode_rewards_and_graph_damage(rrd: Path, synth: SynthRun) -> None:
    ep = read_run(synth.path).frame("/episodes")
    for teacher in TEACHERS:
        table = _table(rrd, f"/episodes/reward/{teacher}")
        mine = ep[ep.teacher == teacher]
        assert [int(r["tick"]) for r in table] == mine.tick.tolist()
        assert [json.loads(r["Scalars:scalars"])[0] for r in table] == mine.reward.tolist()
    edges = _table(rrd, "/world/graph/edges")
    assert [int(r["tick"]) for r in edges] == synth.graph_ticks
    counts = [json.loads(r["Scalars:scalars"])[0] for r in _table(rrd, "/graph/edges")]
    assert counts == [12, 10]  # the grid's undirected edges, then two removed
    first = edges[0]["LineStrips2D:strips"]  # long cells are cut with "…"
    assert first.startswith("[[[0.0, 0.0], [100.0, 0.0]], [[0.0, 0.0], [0.0, 100.0]]")
    victims = _table(rrd, "/world/graph/victims")
    assert victims[0]["Points2D:labels"] == "[victim site 7, victim site 8]"


def test_rrd_of_a_selection_draws_the_graph_in_force(synth: SynthRun, tmp_path: Path) -> None:
    out = tmp_path / "ep3.rrd"
    r = runner.invoke(app, ["replay", str(synth.path), "--episodes", "3", "--rrd", str(out)])
    assert r.exit_code == 0, r.output
    rows = _rows(out)
    assert rows["/world/swarm0/robots"] == 8
    assert rows["/episodes/reward/dp"] == 1
    assert rows["/world/graph/edges"] == 1  # the damaged graph, carried to tick 16
    edges = _table(out, "/world/graph/edges")
    assert int(edges[0]["tick"]) == 16
    assert [json.loads(r["Scalars:scalars"])[0] for r in _table(out, "/graph/edges")] == [10]
    assert "/events" not in rows  # the damage event happened before the selection


def test_rrd_is_reproducible(rrd: Path, synth: SynthRun, tmp_path: Path) -> None:
    again = tmp_path / "again.rrd"
    assert runner.invoke(app, ["replay", str(synth.path), "--rrd", str(again)]).exit_code == 0
    same = _rerun("rrd", "compare", str(rrd), str(again))
    assert same.returncode == 0, same.stdout + same.stderr
    part = tmp_path / "part.rrd"
    assert (
        runner.invoke(app, ["replay", str(synth.path), "--end", "20", "--rrd", str(part)]).exit_code
        == 0
    )
    assert _rerun("rrd", "compare", str(rrd), str(part)).returncode != 0


def test_rrd_json_together_keeps_stdout_clean(synth: SynthRun, tmp_path: Path) -> None:
    out = tmp_path / "both.rrd"
    r = runner.invoke(
        app, ["replay", str(synth.path), "--rrd", str(out), "--json", "--topics", "^/episodes$"]
    )
    assert r.exit_code == 0
    assert [json.loads(line)["topic"] for line in r.stdout.splitlines()] == ["/episodes"] * 6
    assert r.stderr.startswith("wrote ") and out.exists()


def test_rrd_into_a_missing_directory_is_one_line(synth: SynthRun, tmp_path: Path) -> None:
    r = runner.invoke(app, ["replay", str(synth.path), "--rrd", str(tmp_path / "no" / "x.rrd")])
    assert r.exit_code == 1
    assert r.stderr.startswith("error: cannot write") and r.stderr.count("\n") == 1


@pytest.mark.slow
def test_screenshot_with_the_headless_viewer(synth: SynthRun, tmp_path: Path) -> None:
    from PIL import Image

    png = tmp_path / "view.png"
    screenshot(synth.path, png)
    with Image.open(png) as img:
        assert img.size == (1600, 900)
        colors = img.convert("RGB").getcolors(maxcolors=1 << 16)
    assert colors is not None and len(colors) > 20  # a rendered view, not a blank window
    assert png.stat().st_size < 300_000
