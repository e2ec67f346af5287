"""``edlc replay``: terminal playback, JSON stream, Rerun, verification."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from edlc.cli.common import check_run_file, cli_errors, json_text, print_err

__all__ = ["register", "replay"]


def _verify(run: Path) -> None:
    from edlc.experiment.verify import verify_run

    report = verify_run(run)
    typer.echo(report.describe())
    raise typer.Exit(0 if report.ok else 1)


def _json_stream(playback: Any) -> None:
    out = sys.stdout
    try:
        for record in playback.records():
            out.write(json_text(record, separators=(",", ":")) + "\n")
        out.flush()
    except BrokenPipeError:  # e.g. `| head`: stop quietly, like `mcap cat`
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, out.fileno())
        except (OSError, ValueError, AttributeError):
            pass
        raise typer.Exit(0) from None


def _activity_cell(name: str) -> Callable[[Any], str]:
    """A cell of :func:`_swarm_rows`: how many of a swarm's robots do activity ``name``."""
    return lambda r: str(r.activity.get(name, 0))


def _swarm_rows(view: Any, title: str) -> Any:
    """A table with one column per swarm (fits a narrow terminal for a few swarms)."""
    from rich import box
    from rich.table import Table

    from edlc.replay.playback import ACTIVITY_NAMES

    table = Table(box=box.SIMPLE_HEAD, title=title or None, title_justify="left", pad_edge=False)
    table.add_column("")
    for row in view.swarms:
        table.add_column(f"swarm {row.swarm}", justify="right")
    lines: list[tuple[str, Callable[[Any], str]]] = [("robots", lambda r: str(r.robots))]
    lines += [(k, _activity_cell(k)) for k in ACTIVITY_NAMES]
    lines += [
        ("carrying", lambda r: str(r.carrying)),
        ("reward (tick)", lambda r: f"{r.reward:,.1f}"),
        ("reward (episode)", lambda r: f"{r.episode_reward:,.1f}"),
        ("reward (total)", lambda r: f"{r.total_reward:,.1f}"),
    ]
    for name, cell in lines:
        table.add_row(name, *(cell(row) for row in view.swarms))
    return table


def _counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in counts.items())


def _frame(playback: Any, view: Any) -> Any:
    from rich.console import Group
    from rich.text import Text

    episodes = len(playback.spans)
    head = Text.assemble(
        (playback.path.name, "bold"),
        f"  tick {view.tick}",
        f"  t = {view.time_s:,.1f} s",
        f"  episode {view.episode or '-'}/{episodes or '-'}",
    )
    parts: list[Any] = [head, _swarm_rows(view, "")]
    parts.append(
        Text(
            "messages (this tick / total): "
            + ", ".join(f"{k} {n}/{view.messages_total[k]}" for k, n in view.messages.items())
        )
    )
    parts += [Text(f"world: {text}", style="yellow") for text in view.events]
    return Group(*parts)


def _summary(playback: Any, last: Any, console: Any) -> None:
    from rich import box
    from rich.table import Table

    run = playback.run
    ticks = run.tick_values
    span = f"ticks {ticks[0]}..{ticks[-1]} ({len(ticks)} ticks)" if len(ticks) else "no ticks"
    numbers = sorted(
        {
            v
            for v in (
                s.number
                for s in playback.spans
                if (playback.start is None or s.last_tick >= playback.start)
                and (playback.end is None or s.first_tick < playback.end)
            )
        }
    )
    eps = f"episodes {numbers[0]}..{numbers[-1]}" if numbers else "no episodes"
    console.print(
        f"{playback.path.name}: {span}, {eps}, {playback.count} messages on "
        f"{len(playback.topics)} topics",
        highlight=False,
    )
    topics = Table(box=box.SIMPLE_HEAD, pad_edge=False)
    for name, justify in (("topic", "left"), ("schema", "left"), ("messages", "right")):
        topics.add_column(name, justify=justify)  # type: ignore[arg-type]
    for topic in playback.topics:
        info = run.topics[topic]
        topics.add_row(info.topic, info.schema, str(info.count))
    console.print(topics)
    if last is not None and last.swarms:
        console.print(_swarm_rows(last, f"swarms at tick {last.tick}"))
    if last is not None:
        console.print(f"messages: {_counts(last.messages_total)}", highlight=False)


def _play(playback: Any, rate: float) -> None:
    from rich.console import Console
    from rich.live import Live

    console = Console()
    if not console.is_terminal:
        console = Console(width=max(console.width, 120))
    views = playback.views()
    last = None
    if console.is_terminal:
        step = playback.run.dt_ns / 1e9 / rate if rate > 0 else 0.0
        with Live(console=console, auto_refresh=False, transient=False) as live:
            t0 = time.monotonic()
            first_tick, shown = None, 0.0
            for view in views:
                last = view
                first_tick = view.tick if first_tick is None else first_tick
                if step > 0:
                    delay = t0 + (view.tick - first_tick) * step - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                elif time.monotonic() - shown < 1 / 30:
                    continue  # as fast as possible: draw at most 30 frames per second
                live.update(_frame(playback, view), refresh=True)
                shown = time.monotonic()
            if last is not None:
                live.update(_frame(playback, last), refresh=True)
    else:
        for view in views:
            last = view
    _summary(playback, last, console)


@cli_errors
def replay(
    run: Annotated[Path, typer.Argument(dir_okay=True, help="The run file (.mcap).")],
    rate: Annotated[
        float,
        typer.Option(
            "--rate",
            "-r",
            min=0.0,
            help="Playback speed: simulated seconds per wall second (1 = real "
            "time, tick by tick at dt); 0 = as fast as possible.",
        ),
    ] = 1.0,
    start: Annotated[
        int | None, typer.Option("--start", min=0, help="First tick to play (inclusive).")
    ] = None,
    end: Annotated[
        int | None, typer.Option("--end", min=0, help="Tick to stop before (exclusive).")
    ] = None,
    topics: Annotated[
        str | None,
        typer.Option(
            "--topics",
            help="Only topics matching this regular expression (re.search), e.g. '^/swarm'.",
        ),
    ] = None,
    exclude: Annotated[
        str | None, typer.Option("--exclude", help="Leave out topics matching this regex.")
    ] = None,
    episodes: Annotated[
        str | None,
        typer.Option(
            "--episodes",
            "-e",
            help="Episodes A:B (inclusive, from 1; either side optional, e.g. 3: or :10 or 5).",
        ),
    ] = None,
    as_json: Annotated[
        bool,
        typer.Option(
            "--json",
            help="Print one JSON object per message (topic, tick, "
            "episode, log_time, data) instead of the live view.",
        ),
    ] = False,
    rrd: Annotated[
        Path | None,
        typer.Option(
            "--rrd",
            dir_okay=False,
            help="Write a Rerun recording of the selection to this .rrd file (no viewer).",
        ),
    ] = None,
    rerun: Annotated[
        bool,
        typer.Option("--rerun", help="Open the selection in the Rerun viewer (needs a display)."),
    ] = False,
    screenshot: Annotated[
        Path | None,
        typer.Option(
            "--screenshot",
            dir_okay=False,
            help="Render the Rerun view at the last selected tick to this PNG (headless viewer).",
        ),
    ] = None,
    robot: Annotated[
        int | None,
        typer.Option(
            "--robot",
            min=0,
            metavar="N",
            help="In the Rerun tree panel (--rrd, --rerun, --screenshot), colour robot N's path "
            "(of each swarm) instead of the share of robots per status; needs /xbt/trace.",
        ),
    ] = None,
    verify: Annotated[
        bool,
        typer.Option(
            "--verify",
            help="Re-simulate the run from its recorded config and "
            "check that it reproduces the file.",
        ),
    ] = False,
    fork_at: Annotated[
        int | None,
        typer.Option(
            "--fork-at",
            metavar="TICK",
            help="Fork the run: re-create it to TICK, then continue with the changes below "
            "(--teacher, --design, --set, --more-episodes) into -o FORK.mcap.",
            rich_help_panel="Fork",
        ),
    ] = None,
    fork_out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="The fork's MCAP file.", rich_help_panel="Fork"),
    ] = None,
    fork_teacher: Annotated[
        list[str] | None,
        typer.Option(
            "--teacher",
            "-t",
            help="The fork's teachers: one per teacher of the run ('=' keeps one), e.g. oracle "
            "or dp@3; a comma list or repeated.",
            rich_help_panel="Fork",
        ),
    ] = None,
    fork_design: Annotated[
        Path | None,
        typer.Option("--design", help="The fork's XBT design file.", rich_help_panel="Fork"),
    ] = None,
    fork_sets: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            metavar="KEY=VALUE",
            help="Change a scenario key from the fork tick on (rewards, damage, students...).",
            rich_help_panel="Fork",
        ),
    ] = None,
    more_episodes: Annotated[
        int,
        typer.Option(min=0, help="Episodes to add after the run's last.", rich_help_panel="Fork"),
    ] = 0,
    registry: Annotated[
        Path | None,
        typer.Option(
            help="Registry for NAME@VERSION teachers of a fork (default ./.edlc/registry).",
            envvar="EDLC_REGISTRY",
            rich_help_panel="Fork",
        ),
    ] = None,
) -> None:
    """Play a recorded run back: live terminal view, JSON stream, or Rerun.

    Select ticks (--start inclusive, --end exclusive), episodes (A:B, from 1), topics (regexes).

    The live view shows robots by activity, carrying, rewards and messages per tick.

    When stdout is not a terminal, only a summary is printed. See docs/viewing.md.

    Examples:
        edlc replay runs/small.mcap --rate 20
        edlc replay runs/small.mcap --episodes 2:3 --topics rewards --json
        edlc replay runs/small.mcap --rrd small.rrd && rerun small.rrd
        edlc replay runs/small.mcap --screenshot view.png
        edlc replay runs/traced.mcap --rrd traced.rrd --robot 3
        edlc replay runs/cat.mcap --fork-at 6250 -t oracle -o runs/cat-oracle.mcap
    """
    from edlc.replay.playback import Selection, open_playback, parse_episodes

    check_run_file(run)
    fork_given = bool(fork_teacher or fork_design or fork_sets or more_episodes or fork_out)
    if fork_at is None and fork_given:
        raise typer.BadParameter(
            "--out, --teacher, --design, --set and --more-episodes are for a fork",
            param_hint="--fork-at",
        )
    if fork_at is not None:
        _fork(run, fork_at, fork_out, fork_teacher, fork_design, fork_sets, more_episodes, registry)
        return
    if verify:
        if as_json or rrd or rerun or screenshot:
            raise typer.BadParameter(
                "cannot be combined with --json, --rrd, --rerun or --screenshot",
                param_hint="--verify",
            )
        _verify(run)
    selection = Selection(
        start=start,
        end=end,
        topics=topics,
        exclude=exclude,
        episodes=parse_episodes(episodes) if episodes is not None else None,
    )
    if robot is not None and not (rrd or rerun or screenshot):
        raise typer.BadParameter("is for --rrd, --rerun or --screenshot", param_hint="--robot")
    playback = open_playback(run, selection)
    for warning in playback.run.warnings:
        print_err(f"warning: {warning}")
    if rrd is not None or rerun or screenshot is not None:
        from edlc.replay.rerun import export as rerun_export

        say = print_err if as_json else typer.echo
        carry = any(
            playback.run.topics[t].schema == "edlc.GraphSnapshot" for t in playback.topics
        )  # draw the graph in force at --start
        if rrd is not None:
            report = rerun_export.export_rrd(playback.run, rrd, carry_graph=carry, robot=robot)
            say(report.describe())
        if screenshot is not None:
            path = rerun_export.screenshot(playback.run, screenshot, carry_graph=carry, robot=robot)
            say(f"wrote {path}")
        if rerun:
            report = rerun_export.spawn_viewer(playback.run, carry_graph=carry, robot=robot)
            say(report.describe())
        if as_json:
            _json_stream(playback)
        return
    if as_json:
        _json_stream(playback)
        return
    _play(playback, rate)


def _fork(
    run: Path,
    tick: int,
    out: Path | None,
    teachers: list[str] | None,
    design: Path | None,
    sets: list[str] | None,
    more_episodes: int,
    registry: Path | None,
) -> None:
    from edlc.cli.options import parse_sets
    from edlc.experiment.fork import ForkChanges, fork
    from edlc.lifecycle.registry import open_registry
    from edlc.teachers.factory import parse_teacher_list
    from edlc.xbt.io import dump, load

    if out is None:
        raise typer.BadParameter("a fork needs -o FORK.mcap", param_hint="--out")
    specs = tuple(parse_teacher_list(teachers)) if teachers else ()
    changes = ForkChanges(
        teachers=specs,
        design=None if design is None else dump(load(design), "json"),
        overrides=parse_sets(sets)[0],
        more_episodes=more_episodes,
    )
    source = open_registry(registry) if any("@" in s for s in specs) else None
    result = fork(run, tick, out, changes, registry=source, progress=print_err)
    typer.echo(result.describe())


def register(app: typer.Typer) -> None:
    """Add the ``replay`` command to the app."""
    app.command("replay")(replay)
