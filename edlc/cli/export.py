"""``edlc export``: write the topics of runs as Parquet datasets (see ``docs/datasets.md``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from edlc.cli.common import cli_errors, json_text, print_err

__all__ = ["HELP", "export", "register"]

HELP = (
    "Write each topic of the runs as a Parquet dataset, partitioned by run parameters.\n\n"
    "One folder per topic ([bold]OUT/swarm.state[/bold], episodes, world.graph, "
    "world.graph.nodes, ...), Hive-partitioned by scenario, teachers (the teacher spec), seed "
    "and run (16 digits of the file's sha256); its rows are those of read_run(RUN).frame(TOPIC). "
    "The dataset is written to a temporary folder and renamed into place: an earlier export in "
    "OUT is replaced only once the new one is complete. See docs/datasets.md.\n\n"
    """[bold]Examples[/bold]

  [cyan]edlc export runs/paper -o data/paper[/cyan]                      a sweep's runs

  [cyan]edlc export a.mcap b.mcap -o data/ab --topics /episodes[/cyan]   one topic

  [cyan]edlc export runs/cat.mcap -o data/cat --episodes 2:5[/cyan]      episodes 2, 3, 4
"""
)


@cli_errors
def export(
    sources: Annotated[
        list[Path],
        typer.Argument(
            metavar="RUN.mcap|SWEEP_DIR",
            help="Run files (.mcap), or folders of runs (a sweep's output folder).",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            "-o",
            help="The dataset folder (new, empty, or an earlier export).",
            show_default=False,
        ),
    ],
    topics: Annotated[
        list[str] | None,
        typer.Option(
            "--topics",
            help="Only these topics (repeat the option, or separate with commas).",
            show_default=False,
        ),
    ] = None,
    episodes: Annotated[
        str | None,
        typer.Option(
            "--episodes",
            help="Only episodes A <= e < B, as A:B (or A:, :B, A).",
            show_default=False,
        ),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print what was written as JSON.")
    ] = False,
) -> None:
    """Write each topic of the runs as a Parquet dataset, partitioned by run parameters."""
    from edlc.record.export import export as export_runs

    wanted = None
    if topics:
        wanted = [t.strip() for item in topics for t in item.split(",") if t.strip()]
    result = export_runs(sources, out, topics=wanted, episodes=episodes)
    for text in result.warnings:
        print_err(f"warning: {text}")
    if as_json:
        typer.echo(
            json_text(
                {"path": str(result.path), "runs": result.runs, "rows": result.rows},
                sort_keys=True,
            )
        )
        return
    rows = sum(result.rows.values())
    typer.echo(
        f"exported {len(result.runs)} run(s), {len(result.rows)} dataset(s), {rows} rows "
        f"to {result.path}"
    )
    for name in sorted(result.rows):
        typer.echo(f"  {name}: {result.rows[name]} rows")


def register(app: typer.Typer) -> None:
    """Add the ``export`` command to the app."""
    app.command("export", help=HELP)(export)
