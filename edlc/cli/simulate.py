"""``edlc simulate``: run a scenario and record it to MCAP."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from edlc.cli.common import cli_errors, json_text

__all__ = ["register"]

_SPARK = "▁▂▃▄▅▆▇█"


def sparkline(values: list[float]) -> str:
    """A one-line unicode chart of ``values``."""
    if not values:
        return ""
    lo, hi = min(values), max(values)
    span = (hi - lo) or 1.0
    return "".join(_SPARK[min(7, int((v - lo) / span * 7.999))] for v in values)


def default_out(scenario: str, teachers: list[str], seed: int, mix: bool) -> Path:
    """``runs/<scenario>-<teachers>-s<seed>.mcap`` (e.g. ``runs/paper-static-dp-s0.mcap``)."""
    label = "+".join(t.replace("@", "_") for t in teachers) + ("-mix" if mix else "")
    return Path("runs") / f"{scenario}-{label}-s{seed}.mcap"


def _summary_table(result: Any) -> Any:
    from rich.table import Table

    table = Table(title="total reward per episode", title_justify="left")
    table.add_column("teacher")
    for col in ("first", "worst", "best", "last", "mean"):
        table.add_column(col, justify="right")
    for name in result.teacher_names:
        values = result.rewards(name)
        table.add_row(
            name,
            f"{values[0]:,.0f}",
            f"{min(values):,.0f}",
            f"{max(values):,.0f}",
            f"{values[-1]:,.0f}",
            f"{sum(values) / len(values):,.0f}",
        )
    return table


def simulate(
    scenario: Annotated[
        str,
        typer.Option(
            "--scenario",
            "-s",
            help="Preset (paper-static, paper-catastrophic, "
            "paper-gradual, small) or a scenario TOML file.",
        ),
    ] = "paper-static",
    teacher: Annotated[
        list[str] | None,
        typer.Option(
            "--teacher",
            "-t",
            help="Teacher(s): oracle, dp, dp-black, dp-red, braggart (see below), or "
            "NAME@VERSION from the registry; a comma list or repeated runs one swarm per teacher.",
        ),
    ] = None,
    mix: Annotated[bool, typer.Option(help="One swarm choosing among all teachers.")] = False,
    robots: Annotated[int | None, typer.Option(help="Swarm size (overrides the scenario).")] = None,
    nodes: Annotated[int | None, typer.Option(help="Graph nodes.")] = None,
    episodes: Annotated[int | None, typer.Option(help="Episodes.")] = None,
    ticks: Annotated[int | None, typer.Option(help="Ticks per episode.")] = None,
    seed: Annotated[int | None, typer.Option(help="Seed (overrides the scenario).")] = None,
    world: Annotated[
        str | None,
        typer.Option(
            help="World: graph (one edge per tick) or physics (pymunk bodies driving the edges' "
            "corridors)."
        ),
    ] = None,
    physics_dt: Annotated[
        float | None, typer.Option("--physics-dt", help="Physics step in seconds (physics world).")
    ] = None,
    robot_radius: Annotated[
        float | None, typer.Option(help="Robot radius in graph units (physics world).")
    ] = None,
    speed: Annotated[
        float | None, typer.Option(help="Robot speed in graph units per tick (physics world).")
    ] = None,
    substeps: Annotated[
        int | None, typer.Option(help="Physics steps per tick (physics world).")
    ] = None,
    design: Annotated[
        Path | None, typer.Option(help="XBT design file (default: the bundled rescue tree).")
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Output MCAP file (default runs/<scenario>-<teacher>-s<seed>.mcap)."
        ),
    ] = None,
    trace_xbt: Annotated[bool, typer.Option(help="Record every XBT node visit.")] = False,
    engine: Annotated[
        str,
        typer.Option(
            help="Engine: auto, compiled, batched or reference (identical results; auto is "
            "compiled wherever it applies)."
        ),
    ] = "auto",
    registry: Annotated[
        Path | None,
        typer.Option(help="Teacher registry (default ./.edlc/registry).", envvar="EDLC_REGISTRY"),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress, no summary.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Run a scenario with a swarm and its teachers, and record every tick to MCAP.

    Examples:
      edlc simulate                        # paper-static, 50 robots, dp
      edlc simulate -s paper-catastrophic -t oracle,dp-red,dp-black
      edlc simulate -s small --episodes 3 -o runs/try.mcap
      edlc simulate --world physics --robots 50 --episodes 10
      edlc simulate -s paper-gradual -t dp-red,dp-black --mix

    Teachers (docs/teachers.md):
      oracle    the true map, epsilon 0, never learns (stale after damage)
      dp        the original code's DP teacher, exactly: eps <- min(0.8,
                25 eps ratio^0.6), ratio infinite on any failure or new
                edge, pinned at 0.01 once reached
      dp-black  the paper's black teacher, eager to exploit: eps <-
                clip(3 eps err^0.6, 0.01, 0.8) on the bounded plan error;
                replans every 10 ticks (a deviation from the original)
      dp-red    the paper's red teacher, explores on model error: eps <-
                clip(10 eps err^0.6, 0.01, 0.8); replans per episode
      braggart  the oracle's routes, promising 3x what they deliver
    """
    from edlc.experiment import RunConfig, run
    from edlc.lifecycle.registry import open_registry
    from edlc.sim.rescue.compiled import RESCUE_ENGINES
    from edlc.sim.scenario import load_scenario
    from edlc.teachers.factory import parse_teacher_list
    from edlc.xbt.io import load

    if engine not in RESCUE_ENGINES:
        raise typer.BadParameter(
            f"{engine!r} is not one of {', '.join(RESCUE_ENGINES)}", param_hint="--engine"
        )
    if world is not None and world not in ("graph", "physics"):
        raise typer.BadParameter(f"{world!r} is not one of graph, physics", param_hint="--world")
    overrides = {
        k: v
        for k, v in (
            ("robots", robots),
            ("nodes", nodes),
            ("episodes", episodes),
            ("ticks", ticks),
            ("seed", seed),
            ("world", world),
            ("physics.dt", physics_dt),
            ("physics.robot_radius", robot_radius),
            ("physics.speed", speed),
            ("physics.substeps", substeps),
        )
        if v is not None
    }
    sc = load_scenario(scenario, overrides)
    teachers = parse_teacher_list(teacher or ["dp"])
    kwargs: dict[str, Any] = {} if design is None else {"design": load(design)}
    config = RunConfig(
        scenario=sc, teachers=tuple(teachers), mix=mix, trace_xbt=trace_xbt, engine=engine, **kwargs
    )
    source = open_registry(registry)  # opened here, read only for NAME@VERSION teachers
    name = Path(scenario).stem if scenario.endswith(".toml") else scenario
    path = out or default_out(name, teachers, sc.seed, mix)
    progress_cb = None
    show = not quiet and not json_out
    if not quiet:
        from edlc._jit import set_compile_notice

        set_compile_notice(lambda text: typer.echo(text, err=True))
    if show:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        bar = Progress(
            TextColumn("[bold]simulate"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.description}"),
            console=Console(stderr=True),
            disable=not sys.stderr.isatty(),
            transient=True,
        )
        task = bar.add_task("", total=sc.episodes)

        def progress_cb(ep: Any) -> None:
            text = "  ".join(f"{k} {v:,.0f}" for k, v in ep.reward.items())
            bar.update(task, advance=1, description=f"episode {ep.episode}: {text}")

        with bar:
            result = run(config, path, progress=progress_cb, registry=source)
    else:
        result = run(config, path, registry=source)
    if json_out:
        typer.echo(
            json_text(
                {
                    "path": str(result.path),
                    "ticks": result.ticks,
                    "robot_ticks": result.robot_ticks,
                    "wall_seconds": round(result.wall_seconds, 3),
                    "rewards": {n: result.rewards(n) for n in result.teacher_names},
                }
            )
        )
        return
    if quiet:
        return
    from rich.console import Console

    console = Console()
    console.print(_summary_table(result))
    for name in result.teacher_names:
        console.print(f"{name:>10} {sparkline(result.rewards(name))}", highlight=False)
    rate = result.robot_ticks / max(result.wall_seconds, 1e-9)
    console.print(
        f"recorded {result.ticks:,} ticks x {sc.robots} robots in "
        f"{result.wall_seconds:.1f} s ({rate:,.0f} robot-ticks/s) -> [bold]{result.path}"
    )
    console.print(
        f"next: [cyan]edlc info {result.path}[/]   [cyan]edlc replay {result.path} "
        f"--rrd {Path(path).with_suffix('.rrd')}[/]"
    )


def register(app: typer.Typer) -> None:
    """Add ``simulate`` to the app."""
    app.command("simulate")(cli_errors(simulate))
