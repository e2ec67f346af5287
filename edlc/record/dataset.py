"""Reading an exported dataset back: :func:`read_dataset` (see :mod:`edlc.record.export`)."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa  # type: ignore[import-untyped]
import pyarrow.compute as pc  # type: ignore[import-untyped]
import pyarrow.dataset as ds  # type: ignore[import-untyped]

from edlc.record.errors import RecordError
from edlc.record.export import MANIFEST, RUNS, topic_folder

__all__ = ["PARTITIONING", "dataset_topics", "read_dataset"]

PARTITIONING = ds.partitioning(
    pa.schema(
        [
            ("scenario", pa.string()),
            ("teachers", pa.string()),
            ("seed", pa.int64()),
            ("run", pa.string()),
        ]
    ),
    flavor="hive",
)
"""The partitioning of every topic's dataset (its columns typed)."""


def _root(path: Path) -> Path | None:
    """The dataset folder holding ``path`` (itself or its parent), if any."""
    for folder in (path, path.parent):
        if (folder / MANIFEST).is_file():
            return folder
    return None


def dataset_topics(path: str | os.PathLike[str]) -> dict[str, str]:
    """The datasets of an export: folder name (``swarm.state``) -> topic (``/swarm/state``).

    Raises:
        RecordError: ``path`` is not an exported dataset.
    """
    root = Path(path)
    try:
        manifest = json.loads((root / MANIFEST).read_text(encoding="utf-8"))
        return {name: str(d["topic"]) for name, d in manifest["datasets"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise RecordError(f"{root}: not an edlc dataset ({MANIFEST}: {exc})") from None


def _expression(where: Any) -> ds.Expression:
    if isinstance(where, ds.Expression):
        return where
    if isinstance(where, Mapping):
        terms = []
        for key, value in where.items():
            column = pc.field(key)
            if isinstance(value, (list, tuple, set, frozenset)):
                terms.append(column.isin(list(value)))
            else:
                terms.append(column == value)
        if not terms:
            raise RecordError("filter: no column given")
        expression = terms[0]
        for term in terms[1:]:
            expression = expression & term
        return expression
    raise RecordError(
        f"filter: a dict of column -> value(s) or a pyarrow expression, not {where!r}"
    )


def read_dataset(
    path: str | os.PathLike[str],
    topic: str | None = None,
    *,
    filter: Mapping[str, Any] | ds.Expression | None = None,
    columns: Sequence[str] | None = None,
) -> ds.Dataset | pd.DataFrame:
    """Open a topic of an exported dataset (``edlc export``), or read its rows into pandas.

    Example:
        >>> import edlc
        >>> states = edlc.read_dataset("data/paper", "/swarm/state")          # doctest: +SKIP
        >>> states.count_rows()                                               # doctest: +SKIP
        >>> edlc.read_dataset("data/paper", "/episodes", filter={"seed": 0})  # doctest: +SKIP

    Args:
        path: The dataset folder (``-o`` of ``edlc export``), or one topic's folder in it.
        topic: The topic (``/swarm/state``) or its folder name (``swarm.state``,
            ``world.graph.nodes``); ``None`` when ``path`` is a topic's folder. ``"runs"``:
            the table of runs.
        filter: Rows to read: ``{"seed": 0, "teachers": ["dp", "oracle,dp"]}`` (each key a
            column, equal to the value or one of the values), or a ``pyarrow.dataset``
            expression. Given: the rows as a pandas DataFrame.
        columns: Only these columns (with ``filter``; partition columns included).

    Returns:
        The ``pyarrow.dataset.Dataset`` (partition columns ``scenario``, ``teachers``, ``seed``,
        ``run`` typed), or, with ``filter``, a DataFrame of the matching rows.

    Raises:
        RecordError: Not a dataset, or no such topic in it.
    """
    p = Path(path)
    if not p.is_dir():
        raise RecordError(f"{p}: no such dataset folder")
    root = _root(p)
    if root is None:
        raise RecordError(f"{p}: not an edlc dataset (no {MANIFEST}; made by edlc export)")
    if topic is None:
        if p == root:
            names = ", ".join(sorted(dataset_topics(root).values()))
            raise RecordError(f"{p}: give a topic (the dataset has: {names})")
        folder = p
    else:
        known = dataset_topics(root)
        name = topic if topic in known or topic == RUNS else topic_folder(topic)
        if name not in known and name != RUNS:
            choices = ", ".join(sorted(known.values()))
            raise RecordError(f"no topic {topic!r} in the dataset {root} (topics: {choices})")
        folder = root / name
    if folder.name == RUNS:
        dataset = ds.dataset(folder, format="parquet")
    else:
        dataset = ds.dataset(folder, format="parquet", partitioning=PARTITIONING)
    if filter is None:
        return dataset
    table = dataset.to_table(
        columns=list(columns) if columns is not None else None, filter=_expression(filter)
    )
    return table.to_pandas()
