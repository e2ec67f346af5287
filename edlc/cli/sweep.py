"""``edlc sweep``: run a grid of recorded runs on a process pool or a Dask cluster."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from edlc.cli.common import cli_errors, json_text, print_err
from edlc.cli.options import SETS, parse_sets
from edlc.cli.track import TrackOpt, track_at_end

__all__ = ["register", "sweep"]

HELP = (
    "Run many recorded runs (seeds x scenarios x teachers) from a sweep spec, resumably.\n\n"
    "Every point of the spec's grid is an ordinary run recorded to "
    "[bold]OUTPUT/<name>.mcap[/bold]; points already recorded are skipped, failures are "
    "isolated in [bold]<name>.error.txt[/bold], and the results are gathered in "
    "results.parquet / results.csv, summary.csv and reward.png. See docs/sweeps.md.\n\n"
    """[bold]Examples[/bold]

  [cyan]edlc sweep datasets/sweeps/tiny.toml --dry-run[/cyan]       list the points

  [cyan]edlc sweep datasets/sweeps/paper-seeds.toml[/cyan]          a process pool

  [cyan]edlc sweep SPEC.toml --workers 1[/cyan]                     one point at a time

  [cyan]edlc sweep SPEC.toml --dask-local 2[/cyan]                  a local Dask cluster

  [cyan]edlc sweep SPEC.toml --scheduler tcp://head:8786[/cyan]     a running Dask cluster
"""
)


class _Bar:
    """Rich progress over points, on stderr, off when stderr is not a terminal."""

    def __init__(self, enabled: bool) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        self.bar = Progress(
            TextColumn("[bold]sweep"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("{task.description}"),
            console=Console(stderr=True),
            disable=not enabled or not sys.stderr.isatty(),
            transient=True,
        )
        self.task: Any = None
        self.failed = 0

    def start(self, total: int, skipped: int) -> None:
        self.bar.start()
        self.task = self.bar.add_task(f"{skipped} done before" if skipped else "", total=total)

    def done(self, outcome: Any) -> None:
        self.failed += outcome.status == "failed"
        note = f"  [red]{self.failed} failed[/]" if self.failed else ""
        self.bar.update(self.task, advance=1, description=f"{outcome.name}{note}")

    def stop(self) -> None:
        self.bar.stop()


def _fmt(mean: float, low: float, high: float) -> str:
    if math.isnan(mean):
        return "-"
    if math.isnan(low):
        return f"{mean:,.0f}"
    return f"{mean:,.0f} ± {(high - low) / 2:,.0f}"


def _summary_table(result: Any) -> Any:
    from rich.table import Table

    summary = result.summary
    table = Table(
        title="per configuration across seeds: mean ± 95% CI half-width", title_justify="left"
    )
    config = list(summary.columns[: summary.columns.get_loc("teacher")])
    config = [c for c in config if summary[c].astype(str).nunique() > 1 or c == "scenario"]
    for col in (*config, "teacher"):
        table.add_column(col)
    for col in ("n", "failed", "reward mean", "reward last", "reward best"):
        table.add_column(col, justify="right")
    for _, row in summary.iterrows():
        teacher = row["teacher"]
        cells = [str(row[c]) for c in config] + [teacher if isinstance(teacher, str) else "-"]
        cells += [str(row["n"]), str(row["failed"])]
        for metric in ("reward_mean", "reward_last", "reward_best"):
            cells.append(
                _fmt(
                    *(
                        float(row.get(f"{metric}.{s}", math.nan))
                        for s in ("mean", "ci_low", "ci_high")
                    )
                )
            )
        table.add_row(*cells)
    return table


def _dry_run(sweep: Any, limit: int | None, as_json: bool) -> None:
    from edlc.lifecycle.sweep import describe_points, survey

    rows = describe_points(survey(sweep))
    to_run = [r for r in rows if r["state"] != "done"]
    if limit is not None:
        to_run = to_run[: max(limit, 0)]
    if as_json:
        typer.echo(
            json_text(
                {
                    "output": str(sweep.output),
                    "points": rows,
                    "would_run": [r["name"] for r in to_run],
                },
                default=str,
            )
        )
        return
    typer.echo(f"{len(rows)} points -> {sweep.output}")
    width = len(str(len(rows)))
    for i, row in enumerate(rows, 1):  # one line a point: names are never cut
        typer.echo(f"  {i:>{width}}  {row['state']:<8} {row['name']}")
    done = sum(r["state"] == "done" for r in rows)
    typer.echo(f"would run {len(to_run)} of {len(rows)} points ({done} done)")


@cli_errors
def sweep(
    spec: Annotated[
        Path, typer.Argument(metavar="SPEC.toml", help="The sweep spec.", show_default=False)
    ],
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            "-w",
            help="Local pool processes (default: the CPU count; 0: run in this process).",
            show_default=False,
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            help="Run on the Dask scheduler at this address (tcp://HOST:PORT).",
            show_default=False,
        ),
    ] = None,
    dask_local: Annotated[
        int | None,
        typer.Option(
            "--dask-local",
            help="Start a Dask LocalCluster of N worker processes.",
            show_default=False,
        ),
    ] = None,
    transfer: Annotated[
        bool,
        typer.Option(
            "--transfer",
            help="Dask: send recordings back through the scheduler "
            "(workers without a filesystem shared with this machine).",
        ),
    ] = False,
    connect_timeout: Annotated[
        float,
        typer.Option("--connect-timeout", help="Seconds to wait for the Dask scheduler.", min=0.1),
    ] = 30.0,
    output: Annotated[
        Path | None,
        typer.Option(
            "--output", "-o", help="Output folder instead of the spec's output.", show_default=False
        ),
    ] = None,
    limit: Annotated[
        int | None,
        typer.Option(
            "--limit", help="Run at most N of the points not done yet.", show_default=False
        ),
    ] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="List the points; run none.")] = False,
    registry: Annotated[
        Path | None,
        typer.Option(
            help="Teacher registry for NAME@VERSION teachers (default ./.edlc/registry).",
            envvar="EDLC_REGISTRY",
            show_default=False,
        ),
    ] = None,
    sets: SETS = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress, no table.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    track: TrackOpt = False,
) -> None:
    """Run the points of a sweep spec that are not recorded yet, and aggregate the results.

    Every point is checked before the first one runs (and by --dry-run). --set KEY=VALUE sets a
    scenario parameter of every point (over the spec's [overrides]; the grid's values win).
    """
    from edlc.lifecycle.sweep import Backend, load_sweep, run_sweep

    if scheduler is not None and dask_local is not None:
        raise typer.BadParameter(
            "give --scheduler or --dask-local, not both", param_hint="--dask-local"
        )
    if workers is not None and (scheduler is not None or dask_local is not None):
        raise typer.BadParameter(
            "--workers is for the local pool; a Dask cluster has its own workers",
            param_hint="--workers",
        )
    if transfer and scheduler is None and dask_local is None:
        raise typer.BadParameter(
            "--transfer needs --scheduler or --dask-local", param_hint="--transfer"
        )
    if limit is not None and limit < 0:
        raise typer.BadParameter("must be >= 0", param_hint="--limit")
    loaded = load_sweep(spec, output, parse_sets(sets)[0])
    if dry_run:
        _dry_run(loaded, limit, as_json)
        return
    if scheduler is not None or dask_local is not None:
        backend = Backend.dask(
            scheduler, local=dask_local, transfer=transfer, connect_timeout=connect_timeout
        )
    else:
        backend = Backend.pool(workers)
    bar = _Bar(enabled=not quiet and not as_json)
    try:
        result = run_sweep(loaded, backend, limit=limit, registry=registry, progress=bar)
    finally:
        bar.stop()
    _report(result, quiet, as_json)
    if track:  # every recorded point (run now or before); a warning at worst
        recorded = [
            result.sweep.output / f"{name}.mcap"
            for name, outcome in result.outcomes.items()
            if outcome.status in ("ok", "skipped")
        ]
        track_at_end([p for p in recorded if p.exists()])
    counts = result.counts()
    if result.interrupted:
        print_err(
            f"interrupted: {counts.get('ok', 0)} points finished in this sweep; run the "
            "same command again to go on"
        )
        raise typer.Exit(130)
    if counts.get("failed"):
        print_err(
            f"error: {counts['failed']} of {len(result.outcomes)} points failed (see "
            f"{result.sweep.output}/*.error.txt)"
        )
        raise typer.Exit(1)


def _report(result: Any, quiet: bool, as_json: bool) -> None:
    if as_json:
        typer.echo(json_text(result.to_json(), default=str))
        return
    if quiet:
        return
    from rich.console import Console

    console = Console()
    if not result.summary.empty:
        console.print(_summary_table(result))
    counts = ", ".join(f"{k} {v}" for k, v in sorted(result.counts().items()))
    console.print(
        f"{len(result.outcomes)} points ({counts}) in {result.wall_seconds:.1f} s on "
        f"{result.backend} -> [bold]{result.sweep.output}[/]",
        highlight=False,
    )
    for name, outcome in result.outcomes.items():
        if outcome.status == "failed":
            console.print(f"  [red]failed[/] {name}: {outcome.error}", highlight=False)
    if result.files:
        console.print("wrote " + ", ".join(sorted(result.files)), highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``sweep`` to the app."""
    app.command("sweep", help=HELP)(sweep)
