"""``edlc scenario``: the presets, a fully resolved scenario, a scenario file checked."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from edlc.cli.common import JsonOpt, cli_errors, echo_json
from edlc.cli.options import EPISODES, NODES, ROBOTS, SEED, SETS, TICKS, Format, load_cli_scenario

__all__ = ["register", "scenario_app"]

SCENARIO_HELP = (
    "Scenarios: the presets, a resolved scenario as a file you can run, a file checked.\n\n"
    "[bold]Examples[/bold]\n\n"
    "  [cyan]edlc scenario list[/cyan]   the presets and what they are\n\n"
    "  [cyan]edlc scenario show paper-gradual --set episodes=20 > s.toml[/cyan]   then "
    "[cyan]edlc simulate -s s.toml[/cyan] runs exactly that\n\n"
    "  [cyan]edlc scenario check my.toml[/cyan]   validate without running"
)

scenario_app = typer.Typer(
    help=SCENARIO_HELP,
    no_args_is_help=True,
    rich_markup_mode="rich",
    context_settings={"help_option_names": ["-h", "--help"]},
)


@scenario_app.command("list")
@cli_errors
def list_command(as_json: JsonOpt = False) -> None:
    """The built-in presets with their size and description."""
    from edlc.sim.scenario.presets import preset, preset_names

    rows: list[dict[str, Any]] = []
    for name in preset_names():
        sc = preset(name)
        rows.append(
            {
                "name": name,
                "nodes": sc.nodes,
                "robots": sc.robots,
                "episodes": sc.episodes,
                "ticks": sc.ticks,
                "damage": len(sc.damage),
                "description": sc.description,
            }
        )
    if as_json:
        echo_json(rows)
        return
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        size = f"{r['nodes']} nodes, {r['robots']} robots, {r['episodes']} x {r['ticks']} ticks"
        typer.echo(f"{r['name']:<{width}}  {size:<44}  {r['description']}")


@scenario_app.command("show")
@cli_errors
def show_command(
    name: Annotated[str, typer.Argument(help="Preset name or scenario TOML file.")],
    robots: ROBOTS = None,
    nodes: NODES = None,
    episodes: EPISODES = None,
    ticks: TICKS = None,
    seed: SEED = None,
    sets: SETS = None,
    fmt: Annotated[
        Format, typer.Option("--format", "-f", help="toml (runnable) or json.")
    ] = Format.toml,
) -> None:
    """The fully resolved scenario (after ``base =`` and overrides), every key, as a file.

    ``edlc scenario show NAME [options] > s.toml && edlc simulate -s s.toml`` records the same
    bytes as ``edlc simulate -s NAME [options]``.
    """
    sc = load_cli_scenario(
        name, sets, robots=robots, nodes=nodes, episodes=episodes, ticks=ticks, seed=seed
    )
    if fmt is Format.json:
        typer.echo(json.dumps(sc.to_dict(), indent=2, allow_nan=False))
    else:
        typer.echo(sc.to_toml(), nl=False)


@scenario_app.command("check")
@cli_errors
def check_command(
    path: Annotated[Path, typer.Argument(help="Scenario TOML file (or a preset name).")],
    sets: SETS = None,
    as_json: JsonOpt = False,
) -> None:
    """Validate a scenario without running it: ``ok`` and its size, or one ``error:`` line."""
    sc = load_cli_scenario(str(path), sets)
    summary = {
        "ok": True,
        "name": sc.name,
        "nodes": sc.nodes,
        "robots": sc.robots,
        "episodes": sc.episodes,
        "ticks": sc.ticks,
        "world": sc.world,
        "damage": len(sc.damage),
        "digest": sc.digest(),
    }
    if as_json:
        echo_json(summary)
        return
    typer.echo(
        f"ok: {sc.name}: {sc.nodes} nodes, {sc.robots} robots, {sc.episodes} x {sc.ticks} ticks, "
        f"{sc.world} world, {len(sc.damage)} damage event(s)"
    )


def register(app: typer.Typer) -> None:
    """Add the ``scenario`` group to the app."""
    app.add_typer(scenario_app, name="scenario")
