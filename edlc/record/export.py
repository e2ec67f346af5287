"""Runs as data: write the topics of recorded runs as Hive-partitioned Parquet datasets.

:func:`export` reads each run with :func:`~edlc.record.read_run` and writes every topic (every
table of it: ``/world/graph`` gives ``world.graph`` and ``world.graph.nodes``) as one Parquet
dataset, one folder per topic, partitioned by the run's parameters::

    DIR/
      _edlc_dataset.json                     what was exported (runs, topics, rows)
      runs/part-0.parquet                    one row per run: its parameters and file
      swarm.state/scenario=paper-static/teachers=oracle,dp/seed=0/run=3f2a.../part-0.parquet
      episodes/...
      world.graph/...  world.graph.nodes/...

The rows of a topic's files are exactly the rows of ``read_run(path).frame(topic)`` (long form:
one row per robot per tick for per-robot topics; see ``docs/datasets.md``), with the same column
types (categories as dictionary columns). The partition columns ``scenario``, ``teachers``
(the run's teacher spec, ``oracle,dp``), ``seed`` and ``run`` (the first 16 hex digits of the
file's sha256) are in the folder names only, as Hive partitioning has them: ``pyarrow.dataset``,
DuckDB (``read_parquet('DIR/swarm.state/**/*.parquet', hive_partitioning = true)``) and polars
(``pl.scan_parquet(..., hive_partitioning=True)``) add them as columns.

Writes are atomic: the dataset is written to a temporary folder beside ``DIR`` and renamed into
place at the end; an earlier export in ``DIR`` is replaced only then (a folder that is not an
edlc dataset is never replaced).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa  # type: ignore[import-untyped]
import pyarrow.parquet as pq  # type: ignore[import-untyped]

from edlc.record.decode import DEFAULT_TABLE
from edlc.record.errors import RecordError
from edlc.record.reader import Run, read_run
from edlc.record.recorder import file_sha256 as _sha256

__all__ = [
    "DATASET_FORMAT",
    "MANIFEST",
    "PARTITIONS",
    "ExportResult",
    "export",
    "parse_episodes",
    "topic_folder",
]

MANIFEST = "_edlc_dataset.json"
"""The file that marks a folder as an edlc dataset (and says what is in it)."""
DATASET_FORMAT = 1
"""Version of the layout written (``format`` in the manifest)."""
PARTITIONS = ("scenario", "teachers", "seed", "run")
"""The partition columns, outermost first."""
RUNS = "runs"
"""The folder of the runs table (one row per run)."""

_SAFE = re.compile(r"[^A-Za-z0-9._,+-]")
_SEED_NULL = "__HIVE_DEFAULT_PARTITION__"  # pyarrow's name for a null partition value


def topic_folder(topic: str, table: str = DEFAULT_TABLE) -> str:
    """The folder of a topic's dataset: ``/swarm/state`` -> ``swarm.state``.

    A topic's other tables get their name appended: ``/world/graph`` table ``nodes`` ->
    ``world.graph.nodes``. Characters other than letters, digits and ``._,+-`` are
    percent-encoded.
    """
    name = ".".join(part for part in topic.split("/") if part) or "_"
    if table != DEFAULT_TABLE:
        name = f"{name}.{table}"
    return _escape(name)


def _escape(text: str) -> str:
    return _SAFE.sub(lambda m: "".join(f"%{b:02X}" for b in m.group().encode()), text) or "_"


def parse_episodes(text: str | None) -> tuple[int, int | None] | None:
    """``"A:B"`` -> ``(A, B)`` (episodes ``A <= e < B``); ``"A:"``, ``":B"``, ``"A"`` too.

    Raises:
        RecordError: Not a range of episodes.
    """
    if text is None:
        return None
    m = re.fullmatch(r"\s*(\d*)\s*(:?)\s*(\d*)\s*", text)
    if m is None or not (m.group(1) or m.group(3)):
        raise RecordError(f"--episodes {text!r}: not a range A:B of episodes (e.g. 2:5)")
    lo = int(m.group(1)) if m.group(1) else 0
    if not m.group(2):
        return lo, lo + 1
    hi = int(m.group(3)) if m.group(3) else None
    if hi is not None and hi <= lo:
        raise RecordError(f"--episodes {text!r}: empty range (B must be above A)")
    return lo, hi


@dataclass
class ExportResult:
    """What :func:`export` wrote.

    Attributes:
        path: The dataset folder.
        runs: Run id -> the run's parameters (``file``, ``scenario``, ``teachers``, ``seed``).
        rows: Dataset folder (``swarm.state``) -> rows written.
        messages: Dataset folder -> messages of its topic read (all episodes).
        warnings: What the reader warned about (incomplete or damaged files).
    """

    path: Path
    runs: dict[str, dict[str, Any]] = field(default_factory=dict)
    rows: dict[str, int] = field(default_factory=dict)
    messages: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def _inputs(sources: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """The run files: the files given, and every ``*.mcap`` under the folders given (sorted)."""
    files: list[Path] = []
    for source in sources:
        p = Path(source)
        if p.is_dir():
            found = sorted(
                f
                for f in p.rglob("*.mcap")
                if f.is_file() and not any(part.startswith(".") for part in f.relative_to(p).parts)
            )
            if not found:
                raise RecordError(f"{p}: no .mcap run file in this folder")
            files += found
        elif p.exists():
            files.append(p)
        else:
            raise RecordError(f"{p}: no such file or folder")
    if not files:
        raise RecordError("no run to export (give RUN.mcap files or a sweep folder)")
    unique: dict[Path, Path] = {}
    for f in files:
        unique.setdefault(f.resolve(), f)
    return list(unique.values())


def _parameters(run: Run, path: Path, digest: str) -> dict[str, Any]:
    """The partition values (and more) of a run, from its ``edlc.run`` record."""
    config = run.info.config
    scenario = config.get("scenario")
    name = scenario.get("name") if isinstance(scenario, dict) else None
    teachers = config.get("teachers")
    spec = ",".join(str(t) for t in teachers) if isinstance(teachers, list) else ""
    seed = run.info.seed
    if seed is None and isinstance(scenario, dict) and isinstance(scenario.get("seed"), int):
        seed = scenario["seed"]
    return {
        "run": digest[:16],
        "scenario": str(name or "unknown"),
        "teachers": spec or "none",
        "seed": seed,
        "mix": bool(config.get("mix", False)),
        "file": path.name,
        "sha256": digest,
        "episodes": run.episodes,
        "ticks": run.ticks,
        "complete": run.complete,
        "damaged": run.damaged,
    }


def _partition_path(params: dict[str, Any]) -> str:
    seed = params["seed"]
    values = {
        "scenario": _escape(params["scenario"]),
        "teachers": _escape(params["teachers"]),
        "seed": _SEED_NULL if seed is None else str(int(seed)),
        "run": params["run"],
    }
    return "/".join(f"{k}={values[k]}" for k in PARTITIONS)


def _episode_ticks(
    run: Run, tables: list[tuple[str, str]], lo: int, hi: int | None
) -> tuple[int, int] | None:
    """``(first, last)`` tick of the rows of episodes ``lo <= e < hi`` (``None``: no row)."""
    first, last = None, None
    for topic, table in tables:
        frame = run.frame(topic, table)
        _forget(run, topic)
        if "episode" not in frame.columns or "tick" not in frame.columns or frame.empty:
            continue
        episode = frame["episode"].to_numpy()
        inside = (episode >= lo) if hi is None else (episode >= lo) & (episode < hi)
        if inside.any():
            ticks = frame["tick"].to_numpy()[inside]
            a, b = int(ticks.min()), int(ticks.max())
            first = a if first is None else min(first, a)
            last = b if last is None else max(last, b)
    return None if first is None or last is None else (first, last)


def _select(
    frame: pd.DataFrame, episodes: tuple[int, int | None] | None, ticks: tuple[int, int] | None
) -> pd.DataFrame:
    """The rows of ``episodes`` (by ``episode``, else by the episodes' ``tick`` range)."""
    if episodes is None:
        return frame
    lo, hi = episodes
    if "episode" in frame.columns:
        e = frame["episode"].to_numpy()
        keep = (e >= lo) if hi is None else (e >= lo) & (e < hi)
    elif "tick" in frame.columns and ticks is not None:
        t = frame["tick"].to_numpy()
        keep = (t >= ticks[0]) & (t <= ticks[1])
    else:
        keep = np.zeros(len(frame), dtype=bool)
    return frame[keep].reset_index(drop=True)


def _arrow(frame: pd.DataFrame) -> pa.Table:
    """The frame as an Arrow table: categories as ``dictionary<int32, string>``."""
    table = pa.Table.from_pandas(frame, preserve_index=False)
    fields = []
    for f in table.schema:
        t = f.type
        if pa.types.is_dictionary(t):
            t = pa.dictionary(pa.int32(), pa.string())
        elif pa.types.is_large_string(t):
            t = pa.string()
        fields.append(pa.field(f.name, t))
    schema = pa.schema(fields, metadata=table.schema.metadata)
    return table if schema.equals(table.schema) else table.cast(schema)


def _tables_of(run: Run, topics: set[str] | None) -> list[tuple[str, str]]:
    """Every table of every (selected) topic: ``(topic, table)``, a topic's tables in a row."""
    out: list[tuple[str, str]] = []
    for topic in sorted(run.topics):
        if topics is not None and topic not in topics:
            continue
        out.append((topic, DEFAULT_TABLE))
        if run.topics[topic].schema == "edlc.GraphSnapshot":
            out.append((topic, "nodes"))
    return out


def _forget(run: Run, topic: str, messages: bool = False) -> None:
    """Let go of a topic's decoded tables (and its messages): one topic in memory at a time."""
    run._tables.pop(topic, None)
    if messages:
        run._messages.pop(topic, None)


def _write(table: pa.Table, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path, compression="zstd")


def _unify(folder: Path, files: Sequence[Path]) -> None:
    """Rewrite the files of one dataset whose schemas differ to their common schema.

    (Columns that some runs have and others not, e.g. ``x``/``y`` of continuous worlds, are
    then null in the others; readers see one schema.)
    """
    schemas = [pq.read_schema(f) for f in files]
    if all(s.equals(schemas[0]) for s in schemas[1:]):
        return
    try:
        common = pa.unify_schemas(
            [s.remove_metadata() for s in schemas], promote_options="permissive"
        )
    except (pa.ArrowInvalid, pa.ArrowTypeError) as exc:
        raise RecordError(f"{folder.name}: the runs' columns do not agree ({exc})") from None
    for f, s in zip(files, schemas, strict=True):
        if s.remove_metadata().equals(common):
            continue
        table = pq.read_table(f)
        for name in common.names:
            if name not in table.column_names:
                table = table.append_column(
                    common.field(name), pa.nulls(len(table), common.field(name).type)
                )
        table = table.select(common.names).cast(common)
        _write(table, f)


def _manifest(result: ExportResult, topics: dict[str, str]) -> dict[str, Any]:
    return {
        "format": DATASET_FORMAT,
        "partitions": list(PARTITIONS),
        "runs": result.runs,
        "datasets": {
            name: {
                "topic": topics[name],
                "rows": result.rows[name],
                "messages": result.messages.get(name, 0),
            }
            for name in sorted(result.rows)
        },
    }


def _check_target(out: Path) -> None:
    if not out.exists():
        return
    if not out.is_dir():
        raise RecordError(f"{out} exists and is not a folder: choose another -o")
    if not (out / MANIFEST).is_file() and any(out.iterdir()):
        raise RecordError(
            f"{out} exists and is not an edlc dataset (no {MANIFEST}): choose another -o"
        )


def export(
    sources: Iterable[str | os.PathLike[str]],
    out: str | os.PathLike[str],
    *,
    topics: Iterable[str] | None = None,
    episodes: tuple[int, int | None] | str | None = None,
) -> ExportResult:
    """Write the topics of runs as Parquet datasets, partitioned by the runs' parameters.

    Example:
        >>> from edlc.record.export import export
        >>> result = export(["runs/paper"], "data/paper")            # doctest: +SKIP
        >>> import pyarrow.dataset as ds
        >>> ds.dataset("data/paper/episodes", partitioning="hive").to_table()  # doctest: +SKIP

    Args:
        sources: Run files, and folders (a sweep's output) whose ``*.mcap`` files are read.
        out: The dataset folder. It must not exist, be empty, or hold an earlier export (which
            is replaced, atomically, once the new one is complete).
        topics: Only these topics (``None``: all). A topic no run has is an error.
        episodes: Only episodes ``A <= e < B`` (a pair, or text ``"A:B"``): rows with an
            ``episode`` column by it, the others (poses, log) by the episodes' ticks.

    Returns:
        What was written (:class:`ExportResult`).

    Raises:
        RecordError: An input is missing or not a run, a topic is unknown, ``out`` is not a
            dataset folder, or the runs' columns of one topic do not agree.
        OSError: A file cannot be read or written.
    """
    files = _inputs(sources)
    target = Path(out)
    _check_target(target)
    wanted = None if topics is None else set(topics)
    span = parse_episodes(episodes) if isinstance(episodes, str) else episodes
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=target.parent))
    result = ExportResult(path=target)
    folders: dict[str, str] = {}  # dataset folder -> topic
    written: dict[str, list[Path]] = {}
    seen_topics: set[str] = set()
    try:
        for path in files:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                _export_run(path, wanted, span, tmp, result, folders, written, seen_topics)
            result.warnings += [str(w.message) for w in caught if str(w.message)]
        if wanted is not None and (missing := sorted(wanted - seen_topics)):
            known = ", ".join(sorted(seen_topics)) or "none"
            raise RecordError(f"no topic {', '.join(missing)} in the runs (topics: {known})")
        for name, paths in written.items():
            _unify(tmp / name, paths)
        runs = pd.DataFrame(list(result.runs.values()))
        runs["seed"] = runs["seed"].astype("Int64")
        _write(pa.Table.from_pandas(runs, preserve_index=False), tmp / RUNS / "part-0.parquet")
        text = json.dumps(_manifest(result, folders), indent=2, sort_keys=True)
        (tmp / MANIFEST).write_text(text + "\n", encoding="utf-8")
        _swap(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return result


def _export_run(
    path: Path,
    wanted: set[str] | None,
    span: tuple[int, int | None] | None,
    tmp: Path,
    result: ExportResult,
    folders: dict[str, str],
    written: dict[str, list[Path]],
    seen_topics: set[str],
) -> None:
    """Write the tables of one run into the datasets under ``tmp`` (a table at a time)."""
    run = read_run(path, topics=wanted)
    digest = _sha256(path)
    params = _parameters(run, path, digest)
    if params["run"] in result.runs:  # the same run given twice (a copy)
        return
    result.runs[params["run"]] = params
    seen_topics.update(run.topics)
    tables = _tables_of(run, wanted)
    with_episodes = [(t, n) for t, n in tables if run.topics[t].schema.startswith("edlc.")]
    ticks = None if span is None else _episode_ticks(run, with_episodes, span[0], span[1])
    where = _partition_path(params)
    for k, (topic, table) in enumerate(tables):
        name = topic_folder(topic, table)
        frame = run.frame(topic, table)
        if folders.setdefault(name, topic) != topic or name == RUNS:
            raise RecordError(f"topic {topic}: its folder name {name!r} is taken")
        if clash := sorted(set(PARTITIONS) & set(frame.columns)):
            raise RecordError(f"topic {topic}: column {clash[0]!r} is a partition name")
        rows = _select(frame, span, ticks)
        file = tmp / name / where / "part-0.parquet"
        _write(_arrow(rows), file)
        written.setdefault(name, []).append(file)
        result.rows[name] = result.rows.get(name, 0) + len(rows)
        count = run.topics[topic].count  # the messages the rows come from
        result.messages[name] = result.messages.get(name, 0) + count
        if k + 1 == len(tables) or tables[k + 1][0] != topic:
            _forget(run, topic, messages=True)


def _swap(tmp: Path, target: Path) -> None:
    """Put the finished folder ``tmp`` in place of ``target`` (an earlier export, or nothing)."""
    if not target.exists():
        os.replace(tmp, target)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
    os.replace(target, old / target.name)  # the old data stays whole until the new is in place
    try:
        os.replace(tmp, target)
    except BaseException:
        os.replace(old / target.name, target)
        raise
    finally:
        shutil.rmtree(old, ignore_errors=True)
