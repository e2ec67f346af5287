"""``edlc simulate``: run a scenario and record it to MCAP (``--no-record``: only run it)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from edlc.cli.common import cli_errors, fail, json_text
from edlc.cli.options import (
    EPISODES,
    NODES,
    OUTPUT,
    PHYSICS,
    QUIET,
    ROBOTS,
    SCENARIO,
    SCENARIO_PANEL,
    SEED,
    SETS,
    TEACHERS_PANEL,
    TICKS,
    Engine,
    World,
    load_cli_scenario,
)
from edlc.cli.track import TrackOpt, track_at_end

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


def _refuse_with_no_record(given: dict[str, bool]) -> None:
    """``--no-record`` writes no file: an option that names or needs one is a usage error (exit 2).

    Args:
        given: Option -> whether it was given (``--out``, ``--trace-xbt``, the live views).
    """
    for option, on in given.items():
        if on:
            raise fail(f"{option} needs the recording: it cannot be combined with --no-record", 2)


def _live_view(path: Path, spawn: bool, connect: str | None, save: Path | None) -> Any:
    """The live Rerun stream of ``--rerun``/``--rerun-connect``/``--rerun-save`` (or ``None``)."""
    if sum((spawn, connect is not None, save is not None)) > 1:
        raise typer.BadParameter(
            "give one of --rerun, --rerun-connect, --rerun-save", param_hint="--rerun"
        )
    if not (spawn or connect is not None or save is not None):
        return None
    from edlc.replay.rerun.live import LiveView

    # the file it follows is the run's partial file: run() names it (see `_follow`)
    partial = path.with_name(path.name + ".partial")
    if save is not None:
        return LiveView(partial, "save", str(save), name=path)
    if connect is not None:
        return LiveView(partial, "connect", connect, name=path)
    return LiveView(partial, "spawn", name=path)


def _follow(live: Any) -> Any:
    """``on_partial`` of :func:`~edlc.experiment.run`: the live view reads the run's own file."""

    def on_partial(partial: Path) -> None:
        live.path = partial

    return on_partial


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
    scenario: SCENARIO = "paper-static",
    teacher: Annotated[
        list[str] | None,
        typer.Option(
            "--teacher",
            "-t",
            help="Teacher(s): oracle, dp, dp-black, dp-red, braggart (see below), or "
            "NAME@VERSION from the registry; a comma list or repeated runs one swarm per teacher.",
            rich_help_panel=TEACHERS_PANEL,
        ),
    ] = None,
    mix: Annotated[
        bool,
        typer.Option(help="One swarm choosing among all teachers.", rich_help_panel=TEACHERS_PANEL),
    ] = False,
    robots: ROBOTS = None,
    nodes: NODES = None,
    episodes: EPISODES = None,
    ticks: TICKS = None,
    seed: SEED = None,
    sets: SETS = None,
    world: Annotated[
        World | None,
        typer.Option(
            help="World: graph (one edge per tick) or physics (pymunk bodies driving the edges' "
            "corridors).",
            rich_help_panel=SCENARIO_PANEL,
        ),
    ] = None,
    physics_dt: Annotated[
        float | None,
        typer.Option("--physics-dt", help="Physics step in seconds.", rich_help_panel=PHYSICS),
    ] = None,
    robot_radius: Annotated[
        float | None, typer.Option(help="Robot radius in graph units.", rich_help_panel=PHYSICS)
    ] = None,
    speed: Annotated[
        float | None,
        typer.Option(help="Robot speed in graph units per tick.", rich_help_panel=PHYSICS),
    ] = None,
    substeps: Annotated[
        int | None, typer.Option(help="Physics steps per tick.", rich_help_panel=PHYSICS)
    ] = None,
    design: Annotated[
        Path | None,
        typer.Option(
            help="XBT design file (default: the bundled rescue tree).",
            rich_help_panel=TEACHERS_PANEL,
        ),
    ] = None,
    registry: Annotated[
        Path | None,
        typer.Option(
            help="Teacher registry (default ./.edlc/registry).",
            envvar="EDLC_REGISTRY",
            rich_help_panel=TEACHERS_PANEL,
        ),
    ] = None,
    engine: Annotated[
        Engine,
        typer.Option(
            help="Engine (identical results; auto is compiled wherever it applies).",
            rich_help_panel=TEACHERS_PANEL,
        ),
    ] = Engine.auto,
    threads: Annotated[
        str | None,
        typer.Option(
            help="Threads of the tick kernel: auto (parallel blocks of robots from 512 robots, "
            "on NUMBA_NUM_THREADS threads), 1 (serial) or N (blocks on N threads). The same "
            "bits for any choice.",
            envvar="EDLC_THREADS",
            metavar="auto|N",
            rich_help_panel=TEACHERS_PANEL,
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="Output MCAP file (default runs/<scenario>-<teacher>-s<seed>.mcap).",
            rich_help_panel=OUTPUT,
        ),
    ] = None,
    no_record: Annotated[
        bool,
        typer.Option(
            "--no-record",
            help="Run and print the episode table without writing any file (a quick look; the "
            "recording's cost). Not with --out, --trace-xbt or the live views.",
            rich_help_panel=OUTPUT,
        ),
    ] = False,
    trace_xbt: Annotated[
        bool, typer.Option(help="Record every XBT node visit.", rich_help_panel=OUTPUT)
    ] = False,
    rerun: Annotated[
        bool,
        typer.Option(
            "--rerun",
            help="Watch the run live: stream each episode to a Rerun viewer (spawned).",
            rich_help_panel=OUTPUT,
        ),
    ] = False,
    rerun_connect: Annotated[
        str | None,
        typer.Option(
            metavar="URL",
            help="Stream live to a running Rerun viewer or server (e.g. "
            "rerun+http://127.0.0.1:9876/proxy) instead of spawning one.",
            rich_help_panel=OUTPUT,
        ),
    ] = None,
    rerun_save: Annotated[
        Path | None,
        typer.Option(
            metavar="OUT.rrd",
            help="Stream live into an .rrd file (what --rerun shows; for headless machines).",
            rich_help_panel=OUTPUT,
        ),
    ] = None,
    quiet: QUIET = False,
    json_out: Annotated[
        bool, typer.Option("--json", help="Print the summary as JSON.", rich_help_panel=OUTPUT)
    ] = False,
    track: TrackOpt = False,
) -> None:
    """Run a scenario with a swarm and its teachers, and record every tick to MCAP.

    Examples:
      edlc simulate                        # paper-static, 50 robots, dp
      edlc simulate -s paper-catastrophic -t oracle,dp-red,dp-black
      edlc simulate -s small --episodes 3 -o runs/try.mcap
      edlc simulate --world physics --robots 50 --episodes 10
      edlc simulate -s paper-gradual -t dp-red,dp-black --mix
      edlc simulate -s paper-catastrophic --set damage.0.after_episode=3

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
    if no_record:
        _refuse_with_no_record(
            {
                "--out": out is not None,
                "--trace-xbt": trace_xbt,
                "--rerun": rerun,
                "--rerun-connect": rerun_connect is not None,
                "--rerun-save": rerun_save is not None,
                "--track": track,
            }
        )
    from edlc.experiment import RunConfig, run
    from edlc.experiment.threads import set_threads
    from edlc.lifecycle.registry import open_registry
    from edlc.teachers.factory import parse_teacher_list
    from edlc.xbt.io import load

    sc = load_cli_scenario(
        scenario,
        sets,
        {
            "world": None if world is None else world.value,
            "physics.dt": physics_dt,
            "physics.robot_radius": robot_radius,
            "physics.speed": speed,
            "physics.substeps": substeps,
        },
        robots=robots,
        nodes=nodes,
        episodes=episodes,
        ticks=ticks,
        seed=seed,
    )
    teachers = parse_teacher_list(teacher or ["dp"])
    set_threads(threads)
    kwargs: dict[str, Any] = {} if design is None else {"design": load(design)}
    config = RunConfig(
        scenario=sc,
        teachers=tuple(teachers),
        mix=mix,
        trace_xbt=trace_xbt,
        engine=engine.value,
        **kwargs,
    )
    source = open_registry(registry)  # opened here, read only for NAME@VERSION teachers
    name = Path(scenario).stem if scenario.endswith(".toml") else scenario
    # --no-record: run(config, None) plays the run with no recorder at all (nothing is encoded)
    path = None if no_record else out or default_out(name, teachers, sc.seed, mix)
    live = None if path is None else _live_view(Path(path), rerun, rerun_connect, rerun_save)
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
            if live is not None:
                live.episode_done(ep)

    elif live is not None:
        progress_cb = live.episode_done
    follow = None if live is None else _follow(live)
    try:
        if show:
            with bar:
                result = run(config, path, progress=progress_cb, registry=source, on_partial=follow)
        else:
            result = run(config, path, progress=progress_cb, registry=source, on_partial=follow)
    finally:
        if live is not None:
            live.close()
    if track and result.path is not None:  # a warning at worst: the run is recorded
        track_at_end([result.path])
    if json_out:
        typer.echo(
            json_text(
                {
                    "path": None if result.path is None else str(result.path),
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
    figures = (
        f"{result.ticks:,} ticks x {sc.robots} robots in "
        f"{result.wall_seconds:.1f} s ({rate:,.0f} robot-ticks/s)"
    )
    if path is None:
        console.print(f"ran {figures}, not recorded", highlight=False)
        return
    console.print(f"recorded {figures} -> [bold]{result.path}")
    console.print(
        f"next: [cyan]edlc info {result.path}[/]   [cyan]edlc replay {result.path} "
        f"--rrd {Path(path).with_suffix('.rrd')}[/]"
    )


def register(app: typer.Typer) -> None:
    """Add ``simulate`` to the app."""
    app.command("simulate")(cli_errors(simulate))
