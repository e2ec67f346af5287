"""``edlc diff``: compare two recorded runs message by message (:mod:`edlc.replay.diff`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from edlc.cli.common import check_run_file, cli_errors, json_text, print_err

__all__ = ["diff", "register"]


@cli_errors
def diff(
    a: Annotated[Path, typer.Argument(help="The first run file.")],
    b: Annotated[Path, typer.Argument(help="The second run file.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print the comparison as JSON.")] = False,
    episodes: Annotated[
        str | None,
        typer.Option(
            "--episodes",
            metavar="A:B",
            help="Compare only these episodes (inclusive, from 1; A:, :B or A), e.g. a cut "
            "against the same range of its parent.",
        ),
    ] = None,
) -> None:
    """Compare two runs message by message; exit 0 if identical, 1 if they differ.

    Per topic, messages are compared in log-time order (log time and payload bytes).

    Shows message counts of both runs and the first differing tick; metadata is not compared.

    Examples:
        edlc diff runs/a.mcap runs/b.mcap
        edlc diff runs/a.mcap runs/b.mcap --json | jq .first_difference
        edlc diff runs/cat-25-27.mcap runs/cat.mcap --episodes 25:27
    """
    from edlc.replay.diff import diff_runs
    from edlc.replay.playback import parse_episodes

    selected = None if episodes is None else parse_episodes(episodes)
    for p in (a, b):
        check_run_file(p)
    report = diff_runs(a, b, episodes=selected)
    if as_json:
        typer.echo(json_text(report.to_dict(), sort_keys=True))
    elif report.identical:
        typer.echo(f"identical: {report.messages[0]} messages")
    else:
        rows = [["topic", "A", "B", "first difference"]]
        for t in report.topics:
            rows.append(
                [
                    t.topic,
                    str(t.count_a),
                    str(t.count_b),
                    "-" if t.identical else f"tick {t.first_tick} (message {t.first_index})",
                ]
            )
        widths = [max(len(r[i]) for r in rows) for i in range(4)]
        for r in rows:
            typer.echo(
                "  ".join(
                    c.ljust(w) if i == 0 else c.rjust(w) if i < 3 else c
                    for i, (c, w) in enumerate(zip(r, widths, strict=True))
                ).rstrip()
            )
        first = report.first
        assert first is not None
        typer.echo(f"differ: first difference at tick {first.first_tick} on {first.topic}")
    for side, complete in (("A", report.complete_a), ("B", report.complete_b)):
        if not complete:
            print_err(f"warning: {side} is incomplete (compared as far as it could be read)")
    raise typer.Exit(0 if report.identical else 1)


def register(app: typer.Typer) -> None:
    """Add the ``diff`` command to the app."""
    app.command("diff")(diff)
