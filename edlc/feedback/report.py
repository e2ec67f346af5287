"""The offline report of recorded runs: files (CSV, Parquet, PNG, index.html), tables, JSON.

:func:`write_report` lays out ``DIR`` as::

    DIR/index.html                     the tables and plots of every run
    DIR/summary.csv|.parquet|.json     the combined table: one row per run and teacher
    DIR/metrics.csv|.parquet           every summary figure, long format (run, scope, key, ...)
    DIR/rewards.png                    reward curves of all runs (several runs only)
    DIR/<run>/episodes.csv|.parquet    and swarm_episodes, recovery, trust, damage,
                                       edges_wrong, xbt_failures (see RunMetrics)
    DIR/<run>/summary.json             RunMetrics.summary
    DIR/<run>/reward.png, trust.png, epsilon.png

:func:`print_report` prints the same tables with rich; :func:`metrics_json` gives everything as
JSON-ready data (``edlc report --json``).
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from edlc.feedback.html import RunSection, render_index
from edlc.feedback.metrics import RunMetrics, metrics_long, summary_table
from edlc.feedback.tables import Table, combined_table, run_tables
from edlc.record.output import atomic_path, make_folder

__all__ = ["jsonable", "metrics_json", "print_report", "run_dir_names", "write_report"]


def run_dir_names(metrics: Sequence[RunMetrics]) -> list[str]:
    """Unique, file-name-safe directory names for the runs (``name``, ``name-2``, ...)."""
    names: list[str] = []
    for m in metrics:
        base = re.sub(r"[^A-Za-z0-9._-]+", "-", m.name).strip("-.") or "run"
        name, n = base, 2
        while name in names or name in ("index.html", "summary", "rewards"):
            name, n = f"{base}-{n}", n + 1
        names.append(name)
    return names


_KEPT = "the report is not complete (its index.html was not written)"
"""What a report whose write the file system refused keeps."""


def _write_frame(frame: pd.DataFrame, stem: Path) -> list[Path]:
    csv, parquet = stem.with_suffix(".csv"), stem.with_suffix(".parquet")
    with atomic_path(csv, fsync=False, kept=_KEPT) as tmp:
        frame.to_csv(tmp, index=False)
    with atomic_path(parquet, fsync=False, kept=_KEPT) as tmp:
        frame.to_parquet(tmp, engine="pyarrow", index=False)
    return [csv, parquet]


def _write_text(text: str, path: Path) -> Path:
    with atomic_path(path, fsync=False, kept=_KEPT) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def _write_json(data: Any, path: Path) -> Path:
    return _write_text(json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n", path)


def write_report(
    metrics: Sequence[RunMetrics], out_dir: str | os.PathLike[str], *, plots: bool = True
) -> Path:
    """Write the report of one or more runs.

    Args:
        metrics: The runs' metrics (:func:`~edlc.feedback.metrics.run_metrics`), in order.
        out_dir: The directory (created if needed; files of an earlier report are replaced).
        plots: Write the PNG plots (and show them on the page).

    Every file is written to a temporary name in its folder and renamed over the old one when
    complete, ``index.html`` last: a complete file is never replaced by a half-written one.

    Returns:
        The path of ``index.html``.

    Raises:
        OutputError: The file system refused a write (a full disk, a read-only folder): the
            file named, the files not yet written as they were.
        OSError: Another error of the file system.
    """
    out = Path(out_dir)
    make_folder(out / "index.html")
    sections = []
    for m, name in zip(metrics, run_dir_names(metrics), strict=True):
        d = out / name
        d.mkdir(exist_ok=True)
        files: list[str] = []
        for table, frame in m.tables().items():
            _write_frame(frame, d / table)
            files.append(f"{name}/{table}.csv")
        _write_json(m.summary, d / "summary.json")
        files.append(f"{name}/summary.json")
        images: dict[str, str] = {}
        if plots:
            from edlc.feedback.plots import write_plots

            titles = {
                "reward": "reward per episode",
                "trust": "trust and accepted plans",
                "epsilon": "epsilon and model error",
            }
            for key, path in write_plots(m, d).items():
                images[titles[key]] = f"{name}/{path.name}"
        sections.append(RunSection(m, run_tables(m), images, files))
    _write_frame(summary_table(list(metrics)), out / "summary")
    _write_frame(metrics_long(list(metrics)), out / "metrics")
    _write_json([m.summary for m in metrics], out / "summary.json")
    combined_image = None
    if plots and len(metrics) > 1:
        from edlc.feedback.plots import combined_reward_plot

        combined_reward_plot(metrics, out / "rewards.png")
        combined_image = "rewards.png"
    combined = combined_table(metrics) if len(metrics) > 1 else None
    index = out / "index.html"
    page = render_index(
        sections,
        combined,
        combined_image,
        ["summary.csv", "summary.parquet", "summary.json", "metrics.csv", "metrics.parquet"],
    )
    return _write_text(page, index)  # last: it names only files that are complete


def _rich_table(table: Table) -> Any:
    from rich import box
    from rich.table import Table as RichTable

    t = RichTable(
        title=table.title,
        title_justify="left",
        title_style="bold",
        box=box.SIMPLE_HEAD,
        pad_edge=False,
        padding=(0, 0),
    )
    for i, c in enumerate(table.frame.columns):
        numeric = c in table.right
        t.add_column(
            str(c),
            justify="right" if numeric else "left",
            no_wrap=numeric or i == 0,
            overflow="fold",
        )
    for row in table.frame.itertuples(index=False):
        t.add_row(*(str(v) for v in row))
    return t


def print_report(metrics: Sequence[RunMetrics], console: Any = None) -> None:
    """Print the tables of every run (and the combined table for several runs) with rich.

    Args:
        metrics: The runs' metrics.
        console: A :class:`rich.console.Console` (default: a new one on stdout).
    """
    from rich.console import Console

    console = console or Console()
    for m in metrics:
        s = m.summary
        damage = ", ".join(f"after episode {a}" for a in s["damage_after"]) or "none"
        console.rule(f"[bold]{m.name}[/bold]")
        console.print(
            f"{m.path}  scenario {s.get('scenario')}, {s['episodes']} episodes, "
            f"teachers {', '.join(m.teachers)}{' (mixed)' if s['mix'] else ''}, "
            f"damage {damage}, XBT trace {'yes' if m.traced else 'no'}",
            markup=False,
            highlight=False,
        )
        for table in run_tables(m):
            console.print(_rich_table(table))
    if len(metrics) > 1:
        console.rule("[bold]all runs[/bold]")
        console.print(_rich_table(combined_table(metrics)))


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars made Python, NaN/NA/inf made ``None`` (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if value is None or value is pd.NA or value is pd.NaT:
        return None
    if hasattr(value, "item") and not isinstance(value, str | bytes):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _records(frame: pd.DataFrame) -> list[dict[str, Any]]:
    return [jsonable(r) for r in frame.astype(object).to_dict(orient="records")]


def metrics_json(metrics: Sequence[RunMetrics]) -> list[dict[str, Any]]:
    """Everything of every run as JSON-ready data: summary and every table as records.

    Returns:
        One dict per run: ``run``, ``path``, ``summary`` and ``tables`` (name -> list of row
        dicts; see :meth:`RunMetrics.tables`).
    """
    return [
        {
            "run": m.name,
            "path": str(m.path) if m.path else None,
            "summary": jsonable(m.summary),
            "tables": {name: _records(f) for name, f in m.tables().items()},
        }
        for m in metrics
    ]
