"""``edlc export`` / ``edlc.record.export``: runs as Parquet datasets, read back by pyarrow and
DuckDB with the rows of ``read_run(...).frame(topic)``; ``read_dataset``; atomic writes; one-line
errors for bad input.
"""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import pandas as pd
import pyarrow.dataset as ds
import pytest
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.record import read_run
from edlc.record.dataset import read_dataset
from edlc.record.errors import RecordError
from edlc.record.export import MANIFEST, PARTITIONS, export, parse_episodes, topic_folder

FIXTURES = Path(__file__).resolve().parents[2] / "datasets" / "fixtures"
RUNS = sorted(FIXTURES.glob("*.mcap"))
runner = CliRunner()


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("export") / "data"
    export(RUNS, out)
    return out


def _tables(path: Path) -> list[tuple[str, str]]:
    run = read_run(path)
    out = [(t, "default") for t in run.topics]
    out += [(t, "nodes") for t in run.topics if run.topics[t].schema == "edlc.GraphSnapshot"]
    return out


def _run_id(exported: Path, path: Path) -> str:
    runs = json.loads((exported / MANIFEST).read_text())["runs"]
    return next(r for r, p in runs.items() if p["file"] == path.name)


@pytest.mark.parametrize("path", RUNS, ids=lambda p: p.stem)
def test_every_topic_reads_back_as_the_frame_of_read_run(exported: Path, path: Path) -> None:
    run = read_run(path)
    rid = _run_id(exported, path)
    for topic, table in _tables(path):
        frame = run.frame(topic, None if table == "default" else table)
        dataset = read_dataset(
            exported, topic if table == "default" else topic_folder(topic, table)
        )
        assert isinstance(dataset, ds.Dataset)
        got = dataset.to_table(filter=ds.field("run") == rid).to_pandas()
        assert list(got.columns[-len(PARTITIONS) :]) == list(PARTITIONS)
        got = got.drop(columns=list(PARTITIONS))
        extra = [c for c in got.columns if c not in frame.columns]  # other runs' columns
        assert got[extra].isna().all().all(), (topic, extra)
        pd.testing.assert_frame_equal(got.drop(columns=extra), frame, check_categorical=False)
        for name in frame.select_dtypes("category").columns:
            assert got[name].astype(object).tolist() == frame[name].astype(object).tolist()


def test_the_partitions_are_the_run_parameters(exported: Path) -> None:
    runs = read_dataset(exported, "runs").to_table().to_pandas()
    assert len(runs) == len(RUNS)
    static = runs[runs["file"] == "static.mcap"].iloc[0]
    run = read_run(FIXTURES / "static.mcap")
    assert static["scenario"] == run.config["scenario"]["name"]
    assert static["teachers"] == ",".join(run.config["teachers"])
    assert static["seed"] == run.info.seed
    episodes = read_dataset(exported, "/episodes", filter={"run": static["run"]})
    assert isinstance(episodes, pd.DataFrame)
    assert set(episodes["seed"]) == {run.info.seed}
    assert len(episodes) == run.topics["/episodes"].count


def test_row_counts_match_the_messages_and_duckdb_reads_the_same(exported: Path) -> None:
    duckdb = pytest.importorskip("duckdb")
    manifest = json.loads((exported / MANIFEST).read_text())
    messages: dict[str, int] = {}
    rows: dict[str, int] = {}
    for path in RUNS:
        run = read_run(path)
        for topic, table in _tables(path):
            name = topic_folder(topic, table)
            rows[name] = rows.get(name, 0) + len(run.frame(topic, table))
            messages[name] = messages.get(name, 0) + run.topics[topic].count
    for name, count in rows.items():
        assert manifest["datasets"][name]["rows"] == count
        assert manifest["datasets"][name]["messages"] == messages[name]
        assert read_dataset(exported, name).count_rows() == count
        glob = str(exported / name / "**" / "*.parquet")
        query = f"select count(*) from read_parquet('{glob}', hive_partitioning = true)"
        assert duckdb.sql(query).fetchall() == [(count,)]
    # one row per message: the episode summaries, per run and seed
    glob = str(exported / "episodes" / "**" / "*.parquet")
    by_run = dict(
        duckdb.sql(
            f"select run, count(*) from read_parquet('{glob}', hive_partitioning = true) "
            "group by run"
        ).fetchall()
    )
    for path in RUNS:
        assert by_run[_run_id(exported, path)] == read_run(path).topics["/episodes"].count


def test_duckdb_sees_the_typed_columns(exported: Path) -> None:
    duckdb = pytest.importorskip("duckdb")
    glob = str(exported / "swarm.state" / "**" / "*.parquet")
    types = dict(
        (row[0], row[1])
        for row in duckdb.sql(
            f"describe select * from read_parquet('{glob}', hive_partitioning = true)"
        ).fetchall()
    )
    assert types["tick"] == "BIGINT" and types["robot"] == "INTEGER"
    assert types["carrying"] == "BOOLEAN" and types["reward"] == "DOUBLE"
    assert types["seed"] == "BIGINT" and types["teachers"] == "VARCHAR"


def test_episodes_select_rows_by_episode_and_by_its_ticks(tmp_path: Path) -> None:
    path = FIXTURES / "catastrophic.mcap"
    result = export([path], tmp_path / "d", episodes="1:3", topics=["/swarm/state", "/swarm/poses"])
    assert set(result.rows) == {"swarm.state", "swarm.poses"}
    state = read_dataset(tmp_path / "d", "/swarm/state").to_table().to_pandas()
    poses = read_dataset(tmp_path / "d", "/swarm/poses").to_table().to_pandas()
    assert set(state["episode"]) == {1, 2}
    full = read_run(path).frame("/swarm/state")
    inside = full[(full["episode"] >= 1) & (full["episode"] < 3)]
    assert len(state) == len(inside)
    assert poses["tick"].min() == inside["tick"].min()
    assert poses["tick"].max() == inside["tick"].max()


@pytest.mark.parametrize(
    ("text", "span"), [("2:5", (2, 5)), ("3", (3, 4)), ("4:", (4, None)), (":2", (0, 2))]
)
def test_episode_ranges(text: str, span: tuple[int, int | None]) -> None:
    assert parse_episodes(text) == span


def test_an_earlier_export_is_replaced_only_by_a_complete_one(tmp_path: Path) -> None:
    out = tmp_path / "d"
    export([FIXTURES / "static.mcap"], out)
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    (tmp_path / "bad.mcap").write_bytes(b"not a run")
    with pytest.raises(RecordError):
        export([FIXTURES / "traced.mcap", tmp_path / "bad.mcap"], out)
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before  # untouched
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temp left
    export([FIXTURES / "traced.mcap"], out)
    runs = json.loads((out / MANIFEST).read_text())["runs"]
    assert [r["file"] for r in runs.values()] == ["traced.mcap"]


def test_a_folder_that_is_not_a_dataset_is_never_replaced(tmp_path: Path) -> None:
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    with pytest.raises(RecordError, match="not an edlc dataset"):
        export([FIXTURES / "static.mcap"], tmp_path / "mine")
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"


def test_the_same_run_given_twice_is_exported_once(tmp_path: Path) -> None:
    shutil.copy(FIXTURES / "static.mcap", tmp_path / "copy.mcap")
    result = export([FIXTURES / "static.mcap", tmp_path / "copy.mcap"], tmp_path / "d")
    assert len(result.runs) == 1


def test_a_truncated_run_is_exported_with_a_warning(tmp_path: Path) -> None:
    data = (FIXTURES / "static.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the warnings are collected, not raised
        result = export([tmp_path / "cut.mcap"], tmp_path / "d")
    assert any("incomplete" in w for w in result.warnings)
    assert result.rows["swarm.state"] == len(
        read_run(tmp_path / "cut.mcap", warn=False).frame("/swarm/state")
    )


def test_read_dataset_errors(exported: Path, tmp_path: Path) -> None:
    with pytest.raises(RecordError, match="no topic"):
        read_dataset(exported, "/nope")
    with pytest.raises(RecordError, match="give a topic"):
        read_dataset(exported)
    with pytest.raises(RecordError, match="not an edlc dataset"):
        read_dataset(tmp_path)
    assert read_dataset(exported / "episodes").count_rows() > 0  # a topic's folder


def _one_line(args: list[str], *words: str) -> None:
    result = runner.invoke(app, args)
    assert result.exit_code == 1, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    for word in words:
        assert word in lines[0], (word, lines[0])


def test_bad_input_is_one_line(tmp_path: Path) -> None:
    out = str(tmp_path / "d")
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 7)
    (tmp_path / "empty").mkdir()
    (tmp_path / "text.txt").write_text("hello")
    _one_line(["export", str(tmp_path / "missing.mcap"), "-o", out], "no such file")
    _one_line(["export", str(tmp_path / "text.txt"), "-o", out], "not an MCAP file")
    _one_line(["export", str(tmp_path / "empty"), "-o", out], "no .mcap run file")
    _one_line(["export", str(RUNS[0]), "-o", out, "--episodes", "x"], "--episodes")
    _one_line(["export", str(RUNS[0]), "-o", out, "--episodes", "5:2"], "empty range")
    _one_line(["export", str(RUNS[0]), "-o", out, "--topics", "/nope"], "no topic /nope")
    _one_line(["export", str(RUNS[0]), "-o", str(tmp_path / "text.txt")], "not a folder")
    assert not (tmp_path / "d").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_the_command_writes_a_dataset(tmp_path: Path) -> None:
    result = runner.invoke(
        app, ["export", str(FIXTURES / "static.mcap"), "-o", str(tmp_path / "d"), "--topics",
              "/episodes,/swarm/state", "--json"]
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert set(data["rows"]) == {"episodes", "swarm.state"}
    assert (tmp_path / "d" / MANIFEST).is_file()
