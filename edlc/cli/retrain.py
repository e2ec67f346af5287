"""``edlc retrain``: rebuild a teacher offline from recorded runs and register the new version."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from edlc.cli.common import cli_errors, json_text

__all__ = ["register"]


def retrain_command(
    runs: Annotated[list[Path], typer.Argument(help="Recorded runs (MCAP), folded in order.")],
    teacher: Annotated[str, typer.Option("--teacher", "-t", help="Teacher name in the runs.")],
    source: Annotated[
        str | None,
        typer.Option(
            "--from",
            help="Start from this registry version or alias (default: the "
            "teacher as the first run started it).",
        ),
    ] = None,
    name: Annotated[
        str | None, typer.Option(help="Register under this name (default: the teacher's).")
    ] = None,
    registry: Annotated[
        Path | None,
        typer.Option(help="Teacher registry (default ./.edlc/registry).", envvar="EDLC_REGISTRY"),
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Retrain a teacher from the samples recorded in runs; register it as a new version.

    Examples:
      edlc retrain runs/paper-catastrophic-dp-s0.mcap --teacher dp
      edlc retrain runs/a.mcap runs/b.mcap -t dp --from deployed
    """
    from edlc.lifecycle.registry.model import check_name
    from edlc.lifecycle.retrain import retrain_runs

    if name is not None:  # "" is no name (not "the teacher's"): refused before any work
        check_name(name)
    for path in runs:
        if not path.is_file():
            raise FileNotFoundError(2, "No such file", str(path))
    result, info = retrain_runs(runs, teacher, source=source, registry=registry, name=name)
    if json_out:
        typer.echo(
            json_text(
                {
                    "version": info.spec,
                    "parent": result.parent_version,
                    "samples": result.samples,
                    "changes": result.changes,
                    "evaluation": result.evaluation,
                },
                default=str,
            )
        )
        return
    from rich.console import Console
    from rich.table import Table

    console = Console()
    c, e = result.changes, result.evaluation
    console.print(
        f"registered [bold]{info.spec}[/] from {result.parent_version or 'the run start'}"
        f" ({result.samples:,} samples, {result.episodes_folded} episodes folded)"
    )
    table = Table(show_header=True)
    table.add_column("")
    table.add_column("before", justify="right")
    table.add_column("after", justify="right")
    table.add_row("edges", str(c["edges_before"]), str(c["edges_after"]))
    table.add_row(
        "expected reward",
        f"{c['expected_reward_before']:,.1f}",
        f"{c['expected_reward_after']:,.1f}",
    )
    table.add_row("epsilon", f"{c['epsilon_before']:.3f}", f"{c['epsilon_after']:.3f}")
    for key, label in (
        ("cost_mae", "move-cost error (recorded moves)"),
        ("unknown_moves", "recorded moves on unknown edges"),
        ("wrong_edges", "edges wrong vs the world at the end"),
    ):
        if f"{key}_before" in e:
            table.add_row(label, f"{e[f'{key}_before']:,.2f}", f"{e[f'{key}_after']:,.2f}")
    console.print(table)
    console.print(
        f"edges added {c['edges_added']}, removed {c['edges_removed']}, "
        f"mean cost change {c['mean_cost_change']:.2f}"
    )
    console.print(f"next: [cyan]edlc deploy {info.spec}[/]")


def register(app: typer.Typer) -> None:
    """Add ``retrain`` to the app."""
    app.command("retrain")(cli_errors(retrain_command))
