"""``edlc report``: analyse recorded runs (metrics, tables, plots, an HTML report)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from edlc.cli.common import cli_errors, json_text, print_err

__all__ = ["register", "report"]


@cli_errors
def report(
    runs: Annotated[
        list[Path],
        typer.Argument(
            help="Recorded run files (.mcap); several give one section each plus a combined table.",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            "-o",
            file_okay=False,
            help="Directory for the CSV/Parquet tables, PNG plots and index.html.",
        ),
    ] = Path("report"),
    as_json: Annotated[
        bool,
        typer.Option(
            "--json",
            help="Print the metrics as JSON instead of tables (the files are written too).",
        ),
    ] = False,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Write the PNG plots.")] = True,
) -> None:
    """Analyse recorded runs: rewards, recovery after damage, trust, model errors, XBT failures.

    Per run and teacher:
      reward per episode; episodes to recover 90% of the pre-damage level
      (the mean of the 5 episodes before each damage event);
      epsilon, model error and failure samples per episode;
      trust and plan acceptance;
      the edges the teachers' last models get most wrong against the real graph;
      the XBT nodes that fail most (runs recorded with --trace-xbt).
    Tables are printed (JSON with --json);
    CSV, Parquet, PNG plots and index.html go to --out.

    Examples:
      edlc report runs/paper-catastrophic-oracle+dp-s0.mcap
      edlc report runs/a.mcap runs/b.mcap --out report/ab
      edlc report runs/a.mcap --json | jq '.[0].summary.teachers.dp'
    """
    from edlc.feedback.metrics import run_metrics
    from edlc.feedback.report import metrics_json, print_report, write_report

    metrics = []
    for path in runs:
        if path.is_dir():
            raise IsADirectoryError(21, "is a directory, not a run file", str(path))
        m = run_metrics(path, warn=False)
        for warning in m.warnings:
            print_err(f"warning: {warning}")
        metrics.append(m)
    index = write_report(metrics, out, plots=plots)
    if as_json:
        typer.echo(json_text(metrics_json(metrics), allow_nan=False))
        print_err(f"report: {index}")
        return
    print_report(metrics)
    typer.echo(f"report: {index}")


def register(app: typer.Typer) -> None:
    """Add the ``report`` command to the app."""
    app.command("report")(report)
