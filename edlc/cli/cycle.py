"""``edlc cycle``: iterate deploy -> simulate -> report -> retrain -> gate, with a ledger."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Annotated, Any

import typer

from edlc.cli.common import cli_errors, json_text
from edlc.cli.options import (
    EPISODES,
    NODES,
    OUTPUT,
    QUIET,
    ROBOTS,
    SCENARIO,
    SEED,
    SETS,
    TICKS,
    Gate,
    load_cli_scenario,
)
from edlc.cli.track import TrackOpt, track_at_end

__all__ = ["register"]


def cycle_command(
    iterations: Annotated[int, typer.Option(min=1, help="Turns of the cycle.")] = 3,
    scenario: SCENARIO = "paper-catastrophic",
    teacher: Annotated[str, typer.Option("--teacher", "-t", help="Registry name.")] = "dp",
    kind: Annotated[str, typer.Option(help="Kind of version 1 if the registry has none.")] = "dp",
    gate: Annotated[
        Gate,
        typer.Option(
            help="Promote a candidate only if it is no worse than the deployed version: on a "
            "held-out run (heldout), or forked at the run's worst moment (fork: both numbers)."
        ),
    ] = Gate.off,
    eval_episodes: Annotated[int, typer.Option(min=1, help="Episodes per gate evaluation.")] = 5,
    robots: ROBOTS = None,
    nodes: NODES = None,
    episodes: EPISODES = None,
    ticks: TICKS = None,
    seed: SEED = None,
    sets: SETS = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder of runs and ledger.")] = Path(
        "runs/cycle"
    ),
    registry: Annotated[
        Path | None,
        typer.Option(help="Teacher registry (default ./.edlc/registry).", envvar="EDLC_REGISTRY"),
    ] = None,
    quiet: QUIET = False,
    json_out: Annotated[
        bool, typer.Option("--json", help="Print the ledger as JSON.", rich_help_panel=OUTPUT)
    ] = False,
    track: TrackOpt = False,
) -> None:
    """Run the EDLC cycle and print its ledger.

    Examples:
      edlc cycle --iterations 3 --scenario paper-catastrophic
      edlc cycle -s small --iterations 2 --gate heldout --registry /tmp/reg
      edlc cycle -s paper-catastrophic --gate fork   # judge candidates after the catastrophe
      edlc cycle -s paper-catastrophic --episodes 6 --set damage.0.after_episode=3
    """
    from rich.console import Console
    from rich.table import Table

    from edlc.lifecycle.cycle import run_cycle

    sc = load_cli_scenario(
        scenario, sets, robots=robots, nodes=nodes, episodes=episodes, ticks=ticks, seed=seed
    )
    err = Console(stderr=True)

    def progress(entry: Any) -> None:
        if not json_out and not quiet:
            err.print(
                f"iteration {entry.iteration}: {entry.deployed} early "
                f"{entry.reward_early:,.0f} -> {entry.candidate} {entry.decision}"
            )

    ledger = run_cycle(
        sc,
        teacher=teacher,
        kind=kind,
        iterations=iterations,
        gate=gate.value,
        eval_episodes=eval_episodes,
        registry=registry,
        out_dir=out,
        progress=progress,
    )
    if track:  # the ledger's runs; a warning at worst
        track_at_end([out / "ledger.json"])
    if json_out:
        typer.echo(json_text([asdict(e) for e in ledger], default=str))
        return
    if quiet:
        return
    table = Table(
        title=f"EDLC cycle on {sc.name} (ledger: {out / 'ledger.json'})", title_justify="left"
    )
    columns = [
        "iter",
        "deployed",
        "early reward",
        "mean reward",
        "candidate",
        "eval deployed",
        "eval candidate",
    ]
    if gate is Gate.fork:
        columns += ["fork at ep", "fork deployed", "fork candidate"]
    for col in (*columns, "decision"):
        right = "reward" in col or "eval" in col or "fork" in col
        table.add_column(col, justify="right" if right else "left")

    def fmt(value: float | None) -> str:
        return "-" if value is None else f"{value:,.0f}"

    for e in ledger:
        cells = [
            str(e.iteration),
            e.deployed,
            fmt(e.reward_early),
            fmt(e.reward_mean),
            e.candidate,
            fmt(e.eval_deployed),
            fmt(e.eval_candidate),
        ]
        if gate is Gate.fork:
            cells += [str(e.fork_episode), fmt(e.fork_deployed), fmt(e.fork_candidate)]
        table.add_row(*cells, e.decision)
    Console().print(table)


def register(app: typer.Typer) -> None:
    """Add ``cycle`` to the app."""
    app.command("cycle")(cli_errors(cycle_command))
